"""Gripper masks for the synthesizers, without SAM2 (paper Sec. III-B uses SAM2; no weights exist offline).

Why masks matter: the wrist camera is rigidly mounted on its gripper, so the gripper occupies the same
pixels before and after a camera perturbation. Reprojecting it as if it were scenery drags ~30 % of the
image across the view and scores WORSE than copying the source (FACTS.md §7: 18.1 vs 24.8 dB); keeping it
fixed and inpainting holes from the background only gives 32.0 dB. A depth threshold is a poor mask
(gripper depth spans 5-20 cm, the scene can be 13 cm away), so two honest sources are offered:

* :func:`segmentation_gripper_masks`: the simulator's per-pixel geom ids (exact, simulator datasets);
* :func:`episode_gripper_masks`: from the fixed wrist mount, i.e. pixels whose depth stays constant over
  an episode for a given gripper opening (``lerobot_dcoda.contacts.masks.estimate_masks``), for real data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from .base import ARMS


def camera_rigid_bodies(env: Any, arm: str) -> set[int]:
    """Body ids that move rigidly with ``arm``'s wrist camera: the last UR5e link and the gripper under it.

    The fingers move only when the gripper opens or closes, which a camera perturbation never changes.
    """
    m = env.model
    try:
        root = m.body(f"{arm}/wrist_3_link").id
    except KeyError:
        return set(env._gripper_bodies[arm])
    return set(env._subtree_bodies(root)) | set(env._gripper_bodies[arm])


def render_segmentation(env: Any, camera: str) -> np.ndarray:
    """``int (H, W)``: the MuJoCo body id seen at each pixel of ``camera`` (0, the world body, for none)."""
    r = env._renderer(env._size(camera))
    r.update_scene(env.data, camera=env.cam_id[camera])
    r.enable_segmentation_rendering()
    try:
        seg = r.render()
    finally:
        r.disable_segmentation_rendering()
    geom, kind = seg[..., 0], seg[..., 1]
    is_geom = (kind == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom >= 0)
    return np.where(is_geom, env.model.geom_bodyid[np.clip(geom, 0, env.model.ngeom - 1)], 0).astype(np.int64)


def render_gripper_mask(env: Any, arm: str, camera: str | None = None, extra_bodies: Sequence[int] = ()) -> np.ndarray:
    """``bool (H, W)``: pixels of ``arm``'s own gripper in its wrist view, at the env's current state.

    ``extra_bodies``: further body ids that move with the camera (a jointly grasped object under a shared
    contact-rich translation).
    """
    body_of = render_segmentation(env, camera or f"{arm}_wrist")
    bodies = np.fromiter(camera_rigid_bodies(env, arm) | {int(b) for b in extra_bodies}, dtype=np.int64)
    return (body_of > 0) & np.isin(body_of, bodies)


def object_bodies(env: Any, objects: Sequence[str] | None = None) -> list[int]:
    """Body ids of ``objects`` (default: the task's object bodies) and of everything under them."""
    names = tuple(objects) if objects is not None else tuple(env.task.object_bodies)
    out: set[int] = set()
    for name in names:
        out |= set(env._subtree_bodies(env.model.body(name).id))
    return sorted(out)


def segmentation_gripper_masks(
    env: Any,
    sim_states: np.ndarray,
    arms: Sequence[str] = ARMS,
    cameras: dict[str, str] | None = None,
    with_objects: Sequence[bool] | np.ndarray | None = None,
    objects: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Per-arm ``bool (B, H, W)`` gripper masks at each recorded ``sim.state`` (simulator datasets).

    ``with_objects[i]`` True adds the task objects to sample ``i``'s mask: under a shared contact-rich
    translation the grasped object moves with both cameras, so, like the gripper, it stays put in the image.
    The env's physics state is restored afterwards, so callers can interleave this with rendering.
    """
    saved = env.sim_state()
    states = np.atleast_2d(np.asarray(sim_states, dtype=np.float64))
    out: dict[str, list[np.ndarray]] = {arm: [] for arm in arms}
    try:
        obj = object_bodies(env, objects) if with_objects is not None else []
        for i, s in enumerate(states):
            env.set_sim_state(s)
            extra = obj if with_objects is not None and with_objects[i] else []
            for arm in arms:
                out[arm].append(render_gripper_mask(env, arm, (cameras or {}).get(arm), extra))
    finally:
        env.set_sim_state(saved)
    return {arm: np.stack(v) for arm, v in out.items()}


# Mount-mask settings for the synthesizers (looser than ``estimate_masks``' own, see episode_gripper_masks).
MOUNT_MASK_PARAMS: dict[str, float] = {"tol_m": 0.006, "min_stable": 0.7}


def episode_gripper_masks(
    depth: dict[str, np.ndarray], opening: dict[str, np.ndarray] | None = None, **kwargs: Any
) -> dict[str, np.ndarray]:
    """Per-frame gripper masks ``bool (T, H, W)`` for one (or several concatenated) real episode(s).

    ``depth[arm]``: ``(T, H, W)`` metres; ``opening[arm]``: ``(T,)`` gripper value (0 open, 1 closed), so
    that frames are grouped by how far the fingers are open. ``kwargs`` go to ``estimate_masks``
    (tolerance, bins...). Needs enough frames per opening bin to tell the static gripper from the scene.

    Defaults here (``tol_m=0.006``, ``min_stable=0.7``, looser than ``estimate_masks``' own) were measured
    on recorded, video-coded lift-ball episodes against the simulator's segmentation: median IoU 0.995
    versus 0.76 with 3 mm / 90 % (the coded depth jitters by a few mm on the fingers).
    """
    kwargs = {**MOUNT_MASK_PARAMS, **kwargs}
    from ..contacts.base import ContactInputs
    from ..contacts.masks import estimate_masks

    n = len(next(iter(depth.values())))
    state = np.zeros((n, 14))
    if opening is not None:
        state[:, 6] = opening["left"]
        state[:, 13] = opening["right"]
    inputs = ContactInputs(state=state, action=state.copy(), depth={a: np.asarray(depth[a]) for a in ARMS})
    masks = estimate_masks([inputs], source="depth", **kwargs)
    return {arm: masks.for_frames(arm, None if opening is None else opening[arm], n) for arm in ARMS}


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
