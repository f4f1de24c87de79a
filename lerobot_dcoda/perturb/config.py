"""Perturbation-sampling and relabelling parameters (paper Sec. III-C/D and appendix), as a plain dataclass.

Field types are draccus-compatible so that a CLI can expose them as ``--perturb.<field>=...``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..robots.kinematics import IKConfig

# The paper's appendix states the contactless rotation bounds as +-28.7 degrees (= 0.5 rad); the
# reference implementation samples Euler angles in +-0.5 *degrees*. Both are exposed by name.
#
# Default "code", by measurement (benchmarks/perturbations.py, coordinated_lift_ball): both presets are
# IK-feasible for 100 % of contactless states, but "paper" moves the relabelled joints by a median
# 0.56 rad (max over joints) in a single frame versus 0.045 rad for "code", and turns the 65-degree wrist
# view by up to ~50 degrees (sqrt(3) x 28.7), far beyond what a view-synthesis model can fill from one
# source image; the published results were produced by the code's +-0.5 degrees. The model benchmark agrees
# (benchmarks/results/nvs_quality.json by_range, 7 tasks): copying the source scores 21.5 dB mean PSNR at the
# default, 15.7 at +-0.5 rad, and every synthesizer loses 3-6 dB there (dcoda 25.0 -> 21.0). Downstream:
# benchmarks/downstream.py's method dcoda_paper_rot.
ROTATION_BOUNDS = {"paper": 0.5, "code": math.radians(0.5)}


@dataclass
class PerturbConfig:
    """Where the synthetic cameras go and which frames are replaced (paper Sec. III-C/D)."""

    # Seeds every frame's sampling (with the episode and frame index), so results do not depend on order.
    seed: int = 0
    # k: replace every k-th state of an episode by its augmented twin (paper Sec. III-D, k = 6 default).
    replace_every: int = 6
    # Which residue modulo k is replaced (0: frames 0, k, 2k, ...).
    replace_phase: int = 0
    # Translation magnitude bounds [m_lb, m_ub] (m) for contactless and contact-rich states (appendix: 1-2 cm).
    min_translation: float = 0.01
    max_translation: float = 0.02
    # Contactless rotation bound per Euler axis: "code" (+-0.5 deg, the reference implementation, default),
    # "paper" (+-0.5 rad = +-28.7 deg, as the paper's appendix states), or a number of radians.
    rotation_bound: str = "code"
    # Contact-rich constraints: end-effector height above the table top (d_table, m) and the distance
    # between the two end effectors (d_eff, m), as in the paper's optimisation problem (Sec. III-C).
    table_clearance: float = 0.02
    min_ee_distance: float = 0.05
    # The optimiser's cost uses thresholds tightened by this margin (m) so that the point it stops at
    # is strictly feasible rather than on a constraint boundary.
    cost_margin: float = 0.001
    # scipy.optimize.dual_annealing iterations per round, and rounds (a round ends early at the first
    # feasible point; a point whose full IK check fails is made tabu and the next round starts).
    anneal_maxiter: int = 60
    anneal_rounds: int = 3
    ik: IKConfig = field(default_factory=IKConfig)

    def rotation_bound_rad(self) -> float:
        """The contactless rotation bound in radians, from a preset name or a number."""
        if self.rotation_bound in ROTATION_BOUNDS:
            return ROTATION_BOUNDS[self.rotation_bound]
        try:
            value = float(self.rotation_bound)
        except ValueError:
            raise ValueError(
                f"rotation_bound must be one of {sorted(ROTATION_BOUNDS)} or a number of radians, "
                f"got {self.rotation_bound!r}"
            ) from None
        if not 0.0 <= value <= math.pi:
            raise ValueError(f"rotation_bound must lie in [0, pi] radians, got {value}")
        return value

    def validate(self) -> None:
        """Raise ``ValueError`` naming the offending field."""
        if not 0.0 <= self.min_translation <= self.max_translation:
            raise ValueError(
                f"need 0 <= min_translation <= max_translation, got {self.min_translation}, {self.max_translation}"
            )
        if self.max_translation <= 0.0:
            raise ValueError("max_translation must be positive (metres)")
        if self.replace_every < 1:
            raise ValueError(f"replace_every (k) must be >= 1, got {self.replace_every}")
        if not 0 <= self.replace_phase < self.replace_every:
            raise ValueError(f"replace_phase must lie in [0, replace_every), got {self.replace_phase}")
        if self.anneal_rounds < 1 or self.anneal_maxiter < 1:
            raise ValueError("anneal_rounds and anneal_maxiter must be >= 1")
        self.rotation_bound_rad()
