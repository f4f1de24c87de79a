"""Action relabelling and state replacement (paper Sec. III-D, "Action Labeling and Dataset Construction").

For a frame with wrist-camera pose ``C``, end-effector pose ``E`` and camera-frame perturbation ``T``:

* the synthesised view is taken from ``C' = C T`` (``T`` acts in the camera frame);
* the end effector is rigidly attached to the camera, so it moves with it: ``E' = C T C^-1 E``
  (the reference implementation instead left-multiplies in the world frame, which disagrees with the
  images whenever ``C`` has a rotation; ``tests/test_geometry_relabel.py`` checks the difference);
* the perturbed joints come from IK of ``E'`` seeded with the frame's own joints; an infeasible frame
  keeps its original state (and no synthetic view is made for it);
* every k-th frame of an episode is replaced by its augmented twin; all other frames stay original.

Actions: for absolute joint-position targets the augmented frame keeps the original target (commanding
it from the perturbed state leads the robot back onto the demonstration). For ``delta`` actions
(target minus current state) the label becomes ``original target - perturbed state``. End-effector-space
or other action parameterisations are refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..robots.kinematics import BimanualKinematics
from ..robots.poses import Array, as_pose, inverse
from .config import PerturbConfig
from .sampling import Perturbation, PerturbationSampler, frame_rng

SUPPORTED_ACTION_MODES = ("absolute", "delta")


def perturbed_camera(camera: ArrayLike, perturbation: ArrayLike) -> Array:
    """``C' = C T``: the pose the diffusion model must synthesise the wrist view from."""
    return as_pose(camera, "camera pose") @ as_pose(perturbation, "perturbation")


def relabel_end_effector(camera: ArrayLike, perturbation: ArrayLike, end_effector: ArrayLike) -> Array:
    """``E' = C T C^-1 E``: the end-effector pose consistent with the synthesised view (paper Sec. III-D)."""
    c = as_pose(camera, "camera pose")
    return c @ as_pose(perturbation, "perturbation") @ inverse(c) @ as_pose(end_effector, "end-effector pose")


@dataclass
class RelabelResult:
    """One episode after augmentation; per-arm arrays are keyed by the profile's arm names."""

    state: Array  # (N, state_dim): originals, with augmented rows swapped in
    action: Array  # (N, action_dim)
    augmented: NDArray[np.bool_]  # rows that were replaced
    selected: NDArray[np.bool_]  # rows due for replacement (t % k == phase)
    contact: NDArray[np.bool_]  # contact-rich rows
    camera_perturbation: dict[str, Array]  # T per row, identity where not augmented
    source_camera_pose: dict[str, Array]  # C
    camera_pose: dict[str, Array]  # C' = C T (equals C where not augmented)
    end_effector_pose: dict[str, Array]  # E' (equals E where not augmented)
    reason: list[str] = field(default_factory=list)  # why a selected row was not augmented ("" if it was)
    perturbations: dict[int, Perturbation] = field(default_factory=dict)

    def summary(self) -> dict[str, float]:
        sel = int(self.selected.sum())
        return {
            "frames": int(len(self.state)),
            "selected": sel,
            "augmented": int(self.augmented.sum()),
            "feasible_rate": float(self.augmented.sum() / sel) if sel else 1.0,
            "contact_rich_selected": int((self.selected & self.contact).sum()),
            "contact_rich_augmented": int((self.augmented & self.contact).sum()),
        }


def _contact_rows(contact: ArrayLike | None, n: int) -> NDArray[np.bool_]:
    if contact is None:
        return np.zeros(n, dtype=bool)
    c = np.asarray(contact)
    if c.shape[0] != n:
        raise ValueError(f"contact has {c.shape[0]} rows but the episode has {n} frames")
    if c.ndim == 2:  # per arm: contact-rich if either arm touches the object (paper Sec. III-C)
        c = c.any(axis=1)
    if c.ndim != 1:
        raise ValueError(f"contact must be (N,) or (N, n_arms), got shape {np.shape(contact)}")
    if np.issubdtype(c.dtype, np.floating) and not np.all(np.isfinite(c)):
        raise ValueError("contact flags contain NaN")
    return c.astype(bool)


def relabel_episode(
    kin: BimanualKinematics,
    state: ArrayLike,
    action: ArrayLike,
    contact: ArrayLike | None = None,
    cfg: PerturbConfig | None = None,
    episode_index: int = 0,
    action_mode: str | None = None,
    sampler: PerturbationSampler | None = None,
    twin: int = 0,
) -> RelabelResult:
    """Sample perturbations for every k-th frame, relabel them by IK, and swap the feasible ones in.

    ``state``/``action``: ``(N, state_dim)`` / ``(N, action_dim)`` of one episode; ``contact``: per-frame
    (or per-frame-and-arm) contact flags from the contact decomposition. Seeding is per frame
    (``cfg.seed``, ``episode_index``, frame index, and ``twin`` when > 0: the episode's other augmented copies),
    so reruns and any processing order agree.
    """
    cfg = cfg or PerturbConfig()
    cfg.validate()
    prof = kin.profile
    mode = action_mode or prof.action_mode
    if mode not in SUPPORTED_ACTION_MODES:
        raise ValueError(
            f"action mode {mode!r} cannot be relabelled: D-CODA relabels joint-space actions, either absolute "
            f"targets ('absolute') or target-minus-state ('delta'). Convert end-effector or other actions to "
            f"joint targets first, or set the profile's action_mode to one of {SUPPORTED_ACTION_MODES}."
        )
    s = kin.check_state(state)
    a = np.asarray(action, dtype=np.float64)
    if a.ndim != 2 or a.shape != (len(s), prof.action_dim):
        raise ValueError(
            f"action has shape {np.shape(action)}, expected ({len(s)}, {prof.action_dim}) for profile {prof.name!r}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError("action contains NaN/inf; repair or drop those frames before augmenting")
    n = len(s)
    contact_rows = _contact_rows(contact, n)
    sampler = sampler or PerturbationSampler(kin, cfg)

    poses = kin.poses(s, ("end_effector", "camera"))
    arms = prof.arm_names
    cams = {arm: poses[arm]["camera"] for arm in arms}
    ees = {arm: poses[arm]["end_effector"] for arm in arms}
    selected = (np.arange(n) % cfg.replace_every) == cfg.replace_phase
    rows = np.flatnonzero(selected)
    reason = [""] * n
    perts: dict[int, Perturbation] = {}
    t_all = {arm: np.tile(np.eye(4), (n, 1, 1)) for arm in arms}
    ok = np.zeros(n, dtype=bool)
    for t in rows:
        p = sampler.sample(s[t], bool(contact_rows[t]), frame_rng(cfg.seed, episode_index, t, twin))
        perts[int(t)] = p
        if not p.feasible:
            reason[t] = p.reason
            continue
        ok[t] = True
        for arm in arms:
            t_all[arm][t] = p.transforms[arm]

    # batched IK over all candidate rows, per arm, seeded from each row's own joints
    cand = np.flatnonzero(ok)
    new_state = s.copy()
    new_action = a.copy()
    e_new = {arm: ees[arm].copy() for arm in arms}
    if len(cand):
        targets = {arm: relabel_end_effector(cams[arm][cand], t_all[arm][cand], ees[arm][cand]) for arm in arms}
        res = kin.ik(targets, s[cand], "end_effector", cfg.ik)
        solved = np.all([res[arm].success for arm in arms], axis=0)
        for i, t in enumerate(cand):
            if not solved[i]:
                failed = [arm for arm in arms if not res[arm].success[i]]
                reason[t] = f"IK failed for {', '.join(failed)} (target unreachable within joint limits)"
                ok[t] = False
        good = cand[solved]
        for arm_p in prof.arms:
            arm = arm_p.name
            q_new = res[arm].q[solved]
            q_old = s[good][:, arm_p.state_indices]
            new_state[np.ix_(good, arm_p.state_indices)] = q_new
            e_new[arm][good] = targets[arm][solved]
            if mode == "delta":
                new_action[np.ix_(good, arm_p.action_indices)] = a[np.ix_(good, arm_p.action_indices)] + q_old - q_new
    for arm in arms:
        t_all[arm][~ok] = np.eye(4)
    return RelabelResult(
        state=new_state,
        action=new_action,
        augmented=ok,
        selected=selected,
        contact=contact_rows,
        camera_perturbation=t_all,
        source_camera_pose=cams,
        camera_pose={arm: cams[arm] @ t_all[arm] for arm in arms},
        end_effector_pose=e_new,
        reason=reason,
        perturbations=perts,
    )
