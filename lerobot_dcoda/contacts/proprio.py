"""Proprioceptive contact detection: no images, only ``observation.state`` and ``action``.

Not in the paper (which uses SAM2 masks, §III-B) but the cheapest detector and the only one that
works for datasets without wrist images of the gripper. Two cues per arm, OR-ed:

* **Gripper closed on something.** The gripper is commanded closed (``action`` gripper above
  ``closed_command``) yet its measured opening has stalled (changes less than ``stall_tol`` per
  frame) short of full closure (below ``hold_below``, in the 0 = open ... 1 = closed convention):
  the fingers are blocked by an object. Measured on the simulator's Robotiq 2F-85: a free full
  closure settles at 0.976-0.978 and passes 0.6 / 0.85 / 0.95 while closing (changes > 0.02 per
  frame at 10 Hz); holding the tray handle stalls at 0.82-0.966 and the rope at ~0.70. Hence
  ``hold_below = 0.97`` and ``stall_tol = 0.02``. The closing frame just before a hold also counts
  (``hold_lead = 1``): the fingers meet the object before the opening stops changing (measured:
  lift-tray per-arm F1 0.966 -> 0.981 with it, rope 1.0 -> 0.99 in the hybrid).
* **Arm blocked.** An arm pushing against an object cannot reach its commanded joint target. The
  tracking error ``action - state`` also grows with speed (servo lag) and with gravity, so
  :meth:`fit` regresses each joint's error on its velocity and gravity-like terms (robust least
  squares over the whole dataset, contacts being a minority) and the residual is the unexplained
  part. Contact is on while the largest residual exceeds ``track_on`` rad, with hysteresis
  (stays on down to ``track_off``) and debouncing (``min_run`` frames). Measured on the simulator
  (``benchmarks/contacts.py``, ``proprio_measurements`` in its results): free-motion residuals reach
  p99 0.0014-0.020 rad (max 0.021, lift tray), contact frames have p50 0.0002-0.005 rad: its
  position servos are stiff and its experts slow down in contact, so the cue cannot separate
  contact there (best F1 over all thresholds <= 0.76 per task). The defaults (on 0.05 / off
  0.03 rad, ~2.5x the largest free-motion residual) keep it from firing in free motion; on
  compliant real arms, where pushing leaves a steady error, lower ``track_on`` after measuring a
  few episodes.

Known blind spots, measured: open-fingered squeezes (lift ball, lift drawer) and pushes with
already-closed fingers (push box, push buttons, push block) leave no gripper cue.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .base import ARMS, ContactInputs, ContactMethod, ContactResult, register_method
from .temporal import debounce, hysteresis


def gripper_holding(
    opening: np.ndarray,
    command: np.ndarray,
    *,
    closed_command: float,
    hold_below: float,
    stall_tol: float,
    lead: int = 0,
) -> np.ndarray:
    """Frames where the gripper is commanded closed but has stalled short of full closure.

    ``lead`` also marks up to that many closing frames right before each hold: the fingers meet the
    object during the last part of their travel, before the opening stops changing.
    """
    g = np.asarray(opening, float)
    if g.size == 0:
        return np.zeros(0, bool)
    step_prev = np.abs(np.diff(g, prepend=g[0]))
    step_next = np.abs(np.diff(g, append=g[-1]))
    stalled = (step_prev < stall_tol) | (step_next < stall_tol)
    moved = g > 0.1  # the fingers did close some way (excludes "commanded but not started yet")
    closing = np.asarray(command) > closed_command
    hold = closing & stalled & moved & (g < hold_below)
    if lead > 0:
        for start in np.flatnonzero(hold & ~np.r_[False, hold[:-1]]):
            for t in range(start - 1, max(start - lead, 0) - 1, -1):
                if not (closing[t] and moved[t]):
                    break
                hold[t] = True
    return hold


def _features(q: np.ndarray, j: int) -> np.ndarray:
    """Regressors of joint ``j``'s tracking error: forward/backward velocity, bias, gravity-like terms."""
    # linear extrapolation at both ends, so the first/last frame's missing velocity equals its neighbour's
    qp = np.pad(q, ((1, 1), (0, 0)), mode="reflect", reflect_type="odd") if len(q) > 1 else np.pad(q, ((1, 1), (0, 0)))
    vf, vb = qp[2:, j] - qp[1:-1, j], qp[1:-1, j] - qp[:-2, j]
    cols = [vf, vb, np.ones(len(q))]
    if q.shape[1] >= 4:  # UR/ViperX-like: shoulder, elbow, wrist pitch angles set the gravity torque
        for s in (q[:, 1], q[:, 1] + q[:, 2], q[:, 1] + q[:, 2] + q[:, 3]):
            cols += [np.cos(s), np.sin(s)]
    return np.stack(cols, axis=-1)


def _robust_lstsq(x: np.ndarray, y: np.ndarray, iters: int = 8) -> np.ndarray:
    """Huber-weighted least squares (IRLS): contact frames are outliers, not data to fit."""
    w = np.ones(len(y))
    coef = np.zeros(x.shape[1])
    for _ in range(iters):
        coef, *_ = np.linalg.lstsq(x * w[:, None], y * w, rcond=None)
        r = np.abs(y - x @ coef)
        scale = 1.4826 * np.median(r) + 1e-9
        w = np.where(r < 2 * scale, 1.0, np.sqrt(2 * scale / np.maximum(r, 1e-12)))
    return coef


@register_method("proprio")
@dataclass
class ProprioContacts(ContactMethod):
    """Gripper-holding and arm-blocked cues from state and action only (see the module docstring)."""

    closed_command: float = 0.5
    hold_below: float = 0.97
    stall_tol: float = 0.02
    hold_lead: int = 1
    track_on: float = 0.05
    track_off: float = 0.03
    min_run: int = 2
    use_tracking: bool = True
    coefs: dict[str, list[np.ndarray]] = field(default_factory=dict)

    needs = frozenset({"state", "action"})

    def fit(self, episodes: Sequence[ContactInputs]) -> ProprioContacts:
        """Fit each joint's servo-lag model on the whole dataset (both arms kept apart)."""
        for arm in ARMS:
            per_joint: list[np.ndarray] = []
            ax = episodes[0].arms[arm]
            for j in range(len(ax.state_joints)):
                xs, ys = [], []
                for ep in episodes:
                    q = ep.state[:, ax.state_joints]
                    u = ep.action[:, ep.arms[arm].action_joints]
                    xs.append(_features(q, j))
                    ys.append(u[:, j] - q[:, j])
                per_joint.append(_robust_lstsq(np.concatenate(xs), np.concatenate(ys)))
            self.coefs[arm] = per_joint
        return self

    def tracking_residual(self, episode: ContactInputs, arm: str) -> np.ndarray:
        """Largest per-joint tracking error not explained by servo lag and gravity (rad), per frame."""
        if arm not in self.coefs:
            self.fit([episode])
        ax = episode.arms[arm]
        q = episode.state[:, ax.state_joints]
        u = episode.action[:, ax.action_joints]
        res = [np.abs(u[:, j] - q[:, j] - _features(q, j) @ c) for j, c in enumerate(self.coefs[arm])]
        return np.max(np.stack(res, axis=-1), axis=-1)

    def detect(self, episode: ContactInputs) -> ContactResult:
        self.check(episode)
        n = len(episode)
        flags = np.zeros((n, 2), bool)
        score = np.zeros((n, 2))
        holding = np.zeros((n, 2), bool)
        for a, arm in enumerate(ARMS):
            g, cmd = episode.gripper(arm, "state"), episode.gripper(arm, "action")
            if g is not None and cmd is not None:
                holding[:, a] = gripper_holding(
                    g,
                    cmd,
                    closed_command=self.closed_command,
                    hold_below=self.hold_below,
                    stall_tol=self.stall_tol,
                    lead=self.hold_lead,
                )
            blocked = np.zeros(n, bool)
            if self.use_tracking and n > 2:
                res = self.tracking_residual(episode, arm)
                score[:, a] = res
                blocked = debounce(hysteresis(res, self.track_on, self.track_off), self.min_run)
            flags[:, a] = holding[:, a] | blocked
        return ContactResult(flags, self.name, score, {"gripper_holding": holding})
