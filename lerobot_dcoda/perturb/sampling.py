"""Camera-perturbation sampling (paper Sec. III-C, "Camera Perturbation Sampling").

Contactless states: each arm gets its own random perturbation ``T`` in its camera frame, direction
uniform on the sphere, magnitude ``U[m_lb, m_ub]``, Euler angles ``U[-r, r]`` per axis.

Contact-rich states: ONE shared world translation ``delta`` moves both end effectors together, with
identity rotation, so the grasp geometry (their distance and orientations, paper Appendix "Lack of
Constraint-Enforced Action Sampling") is kept. Each camera's perturbation is that same motion seen from
the camera: ``T_a = C_a^-1 Delta C_a`` (a pure translation ``R_a^T delta``), so that
``E'_a = C_a T_a C_a^-1 E_a = Delta E_a``. ``delta`` is found by ``scipy.optimize.dual_annealing`` over
the paper's normalised variables ``c in [-1, 1]^3`` (``delta = m_ub c``) under its constraints:
magnitude in ``[m_lb, m_ub]``, end effectors at least ``d_table`` above the table, at least ``d_eff``
apart, and IK valid for both arms.

Why the cost is continuous: the reference implementation adds a constant per violated constraint, which
gives the annealer's local search no gradient. Here each term is the *amount* of violation (metres, or
radians scaled to metres), zero exactly where the constraint holds, so the cost means the same thing
(zero iff feasible) but points the search towards the feasible set. Inside the cost the IK term is the
first-order (damped least-squares) joint step from the frame's own joints: its joint-limit violation and
its linear residual. It is cheap enough to evaluate hundreds of times per state; the point the search
stops at is then checked with the full IK solver, and a point that fails that check is made tabu and the
search is repeated (``anneal_rounds``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import dual_annealing

from ..robots.kinematics import BimanualKinematics
from ..robots.poses import Array, euler_xyz_to_matrix, inverse, make_pose, random_unit_vectors
from .config import PerturbConfig

CONSTRAINTS = ("min_translation", "max_translation", "table_clearance", "ee_distance", "ik")
# Joint-space violations (rad) are scaled to be comparable with the metric ones (m).
_RAD_TO_M = 0.1
_TABU_RADIUS = 0.25  # in normalised units (0.25 * m_ub = 5 mm for the 2 cm default)


@dataclass
class Perturbation:
    """The camera-frame perturbation ``T`` per arm for one frame, and how it was found."""

    kind: str  # "contactless" or "contact_rich"
    transforms: dict[str, Array]
    feasible: bool = True
    world_translation: Array | None = None
    reason: str = ""
    # constraint name -> violation (m) at the returned point (contact-rich only; all 0 when feasible)
    violations: dict[str, float] = field(default_factory=dict)
    nfev: int = 0
    rounds: int = 0
    # rounds in which dual annealing ran (0 when the round's random start was already feasible)
    annealed_rounds: int = 0
    seconds: float = 0.0


def frame_rng(seed: int, episode: int, frame: int, twin: int = 0) -> np.random.Generator:
    """The random stream of one frame: reproducible and independent of processing order or batching.

    Twin 0 keeps the three-number key it had before an episode could have several twins, so every single-twin
    dataset draws the same perturbations; twin j > 0 adds itself to the key (a stream of its own).
    """
    key = [int(seed), int(episode), int(frame)] + ([int(twin)] if twin else [])
    return np.random.default_rng(key)


class _ContactRichProblem:
    """Everything the contact-rich cost needs for one frame, precomputed so one evaluation is ~tens of us."""

    def __init__(self, sampler: PerturbationSampler, state: Array) -> None:
        cfg, kin = sampler.cfg, sampler.kin
        self.cfg, self.kin, self.state = cfg, kin, state
        joints = kin.arm_joints(state)
        poses = kin.poses(state, ("end_effector", "camera"))
        self.arms = list(joints)
        self.q = {a: joints[a][0] for a in self.arms}
        self.ee = {a: poses[a]["end_effector"][0] for a in self.arms}
        self.cam = {a: poses[a]["camera"][0] for a in self.arms}
        self.table = kin.profile.table_height
        self.step, self.resid, self.lo, self.hi = {}, {}, {}, {}
        lam = cfg.ik.damping
        for a in self.arms:
            ak = kin.arms[a]
            j = ak.jacobian(self.q[a])[0]  # (6, n) world frame
            # damped least squares: dq = J^T (J J^T + lam I)^-1 [delta; 0]  ->  dq = M delta
            m = j.T @ np.linalg.solve(j @ j.T + lam * np.eye(6), np.eye(6)[:, :3])
            self.step[a] = m
            self.resid[a] = j @ m - np.eye(6)[:, :3]
            self.lo[a], self.hi[a] = ak.lower, ak.upper
        self.tabu: list[Array] = []
        self.nfev = 0

    def violations(self, c: ArrayLike, margin: float = 0.0) -> dict[str, Array]:
        """Per-constraint violation (>= 0, metres) for normalised candidates ``c`` ``(M, 3)``."""
        cfg = self.cfg
        c = np.atleast_2d(np.asarray(c, dtype=np.float64))
        delta = c * cfg.max_translation
        mag = np.linalg.norm(delta, axis=1)
        # The magnitude's margin is at most a quarter of its range: a fixed 1 mm closes a 3-5 mm range to one shell
        # (4 mm exactly), which the annealer never hits, and every contact-rich frame stayed original.
        m_mag = min(margin, 0.25 * (cfg.max_translation - cfg.min_translation))
        out = {
            "min_translation": np.maximum(0.0, cfg.min_translation + m_mag - mag),
            "max_translation": np.maximum(0.0, mag - (cfg.max_translation - m_mag)),
        }
        z = np.stack([self.ee[a][2, 3] + delta[:, 2] for a in self.arms])
        out["table_clearance"] = np.maximum(0.0, self.table + cfg.table_clearance + margin - z).max(0)
        if len(self.arms) >= 2:
            # both end effectors move by the same delta, so their distance is that of the original frame
            pos = [self.ee[a][:3, 3] + delta for a in self.arms]
            dist = np.min([np.linalg.norm(pos[i] - pos[j], axis=1) for i in range(len(pos)) for j in range(i)], 0)
            out["ee_distance"] = np.maximum(0.0, cfg.min_ee_distance + margin - dist)
        else:
            out["ee_distance"] = np.zeros(len(c))
        ik = np.zeros(len(c))
        max_dq = cfg.ik.max_joint_change
        for a in self.arms:
            dq = delta @ self.step[a].T
            qn = self.q[a] + dq
            lim = (np.maximum(0.0, self.lo[a] - qn) + np.maximum(0.0, qn - self.hi[a])).sum(1)
            jump = 0.0 if max_dq is None else np.maximum(0.0, np.abs(dq).max(1) - max_dq)
            res = np.linalg.norm(delta @ self.resid[a].T, axis=1)
            ik += _RAD_TO_M * (lim + jump) + np.maximum(0.0, res - 0.1 * cfg.ik.accept_pos)
        out["ik"] = ik
        return out

    def cost(self, c: Array) -> float:
        """Continuous penalty cost: zero iff every (margin-tightened) constraint holds."""
        self.nfev += 1
        v = self.violations(c, self.cfg.cost_margin)
        total = float(sum(x[0] for x in v.values()))
        for t in self.tabu:  # cone-shaped bump around points whose full IK check failed
            total += max(0.0, _TABU_RADIUS - float(np.linalg.norm(c - t))) * self.cfg.max_translation
        return total

    def targets(self, delta: Array) -> dict[str, Array]:
        shift = make_pose(None, delta)
        return {a: (shift @ self.ee[a])[None] for a in self.arms}


class PerturbationSampler:
    """Samples camera perturbations for frames of one robot (paper Sec. III-C)."""

    def __init__(self, kin: BimanualKinematics, cfg: PerturbConfig | None = None) -> None:
        self.kin = kin
        self.cfg = cfg or PerturbConfig()
        self.cfg.validate()

    # ---------------------------------------------------------------- contactless
    def contactless(self, rng: np.random.Generator) -> Perturbation:
        """Independent per-arm ``T``: uniform direction, magnitude in [m_lb, m_ub], bounded Euler angles."""
        cfg = self.cfg
        bound = cfg.rotation_bound_rad()
        out = {}
        for a in self.kin.profile.arm_names:
            direction = random_unit_vectors(rng, 1)[0]
            mag = rng.uniform(cfg.min_translation, cfg.max_translation)
            rot = euler_xyz_to_matrix(rng.uniform(-bound, bound, 3))
            out[a] = make_pose(rot, direction * mag)
        return Perturbation("contactless", out)

    # --------------------------------------------------------------- contact-rich
    def problem(self, state: ArrayLike) -> _ContactRichProblem:
        """The contact-rich optimisation problem of one frame (exposed for diagnostics and benchmarks)."""
        return _ContactRichProblem(self, self.kin.check_state(state)[:1])

    def contact_rich(self, state: ArrayLike, rng: np.random.Generator) -> Perturbation:
        """One shared world translation for both arms, found by dual annealing with early stopping."""
        t0 = time.perf_counter()
        cfg = self.cfg
        prob = self.problem(state)
        bounds = [(-1.0, 1.0)] * 3
        best_c, best_f = None, np.inf
        rounds = annealed = 0
        for rounds in range(1, cfg.anneal_rounds + 1):  # noqa: B007
            x0 = rng.uniform(-1.0, 1.0, 3)
            f0 = prob.cost(x0)
            if f0 <= 0.0:  # dual_annealing only reports *improvements*; a feasible start is already optimal
                c, f = x0, f0
            else:
                annealed += 1
                res = dual_annealing(
                    prob.cost,
                    bounds,
                    maxiter=cfg.anneal_maxiter,
                    x0=x0,
                    rng=np.random.default_rng(rng.integers(2**63)),
                    callback=lambda _x, fx, _ctx: bool(fx <= 0.0),
                )
                c, f = np.asarray(res.x), float(res.fun)
            if f < best_f:
                best_c, best_f = c, f
            if f > 0.0:
                continue
            delta = c * cfg.max_translation
            ok, viol = self._verify(prob, c, delta)
            if ok:
                return Perturbation(
                    "contact_rich",
                    self._camera_transforms(prob, delta),
                    True,
                    delta,
                    "",
                    viol,
                    prob.nfev,
                    rounds,
                    annealed,
                    time.perf_counter() - t0,
                )
            prob.tabu.append(c)
            best_c, best_f = None, np.inf
        # infeasible: report which constraints could not be met at the best point found
        c = best_c if best_c is not None else (prob.tabu[-1] if prob.tabu else np.zeros(3))
        delta = c * cfg.max_translation
        _, viol = self._verify(prob, c, delta)
        broken = [k for k, v in viol.items() if v > 0.0] or ["ik"]
        eye = {a: np.eye(4) for a in prob.arms}
        return Perturbation(
            "contact_rich",
            eye,
            False,
            None,
            f"no feasible shared translation ({', '.join(broken)} violated)",
            viol,
            prob.nfev,
            rounds,
            annealed,
            time.perf_counter() - t0,
        )

    def _verify(self, prob: _ContactRichProblem, c: Array, delta: Array) -> tuple[bool, dict[str, float]]:
        """The real (untightened) constraints, with the full IK solver for both arms."""
        viol = {k: float(v[0]) for k, v in prob.violations(c).items()}
        geometric_ok = all(viol[k] <= 0.0 for k in CONSTRAINTS if k != "ik")
        if not geometric_ok:
            return False, viol
        res = self.kin.ik(prob.targets(delta), prob.state, "end_effector", self.cfg.ik)
        viol["ik"] = float(sum(0.0 if r.success[0] else max(r.pos_err[0], 1e-6) for r in res.values()))
        return viol["ik"] <= 0.0, viol

    @staticmethod
    def _camera_transforms(prob: _ContactRichProblem, delta: Array) -> dict[str, Array]:
        """``T_a = C_a^-1 Delta C_a``: the shared world motion seen in each camera's own frame."""
        shift = make_pose(None, delta)
        return {a: inverse(prob.cam[a]) @ shift @ prob.cam[a] for a in prob.arms}

    # ---------------------------------------------------------------- one frame
    def sample(self, state: ArrayLike, contact: bool, rng: np.random.Generator) -> Perturbation:
        """Contact-rich optimisation when ``contact`` (either arm touches the object), else random."""
        return self.contact_rich(state, rng) if contact else self.contactless(rng)
