"""Gripper masks for the synthesizers, without SAM2 (paper Sec. III-B uses SAM2; no weights exist offline).

Why masks matter: the wrist camera is rigidly mounted on its gripper, so the gripper occupies the same
pixels before and after a camera perturbation. Reprojecting it as if it were scenery drags ~30 % of the
image across the view and scores WORSE than copying the source (FACTS.md §7: 18.1 vs 24.8 dB); keeping it
fixed and inpainting holes from the background only gives 32.0 dB. A depth threshold is a poor mask
(gripper depth spans 5-20 cm, the scene can be 13 cm away), so two honest sources are offered:

* :func:`segmentation_gripper_masks`: the simulator's per-pixel geom ids (exact, simulator datasets);
* :func:`episode_gripper_masks`: from the fixed wrist mount, i.e. pixels whose depth stays constant over
  an episode for a given gripper opening (``lerobot_dcoda.contacts.masks.estimate_masks``), for real data;
* :func:`rendered_gripper_masks`: the rig's gripper model rendered at each finger opening, for any dataset of
  the simulator's rig (also RGB-only ones); :func:`gripper_masks_for` picks one of these for a dataset.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import mujoco
import numpy as np

from ..contacts.masks import GripperMasks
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


# Held-object masks: what moves rigidly with the wrist camera while both arms hold something.
HELD_MASK_PARAMS: dict[str, float] = {
    "tol_m": 0.006,  # depth agreement with the contact run's median (coded depth jitters a few mm)
    "tol_rgb": 24.0,  # colour agreement, max over channels (0-255)
    "min_stable": 0.8,  # fraction of the run's frames that must agree
    "max_depth_m": 0.35,  # a held object is within reach of the gripper; far walls are not held
    "min_frames": 4,  # shorter contact runs cannot tell held from passing scenery
    "window": 5,  # frames each side a frame is compared with (a pushed object drifts against the gripper)
    "min_motion": 0.1,  # fraction of the non-gripper view that must change: else nothing tells held from scenery
    # with camera poses: how far the camera must travel within a frame's window instead (m, degrees)
    "min_travel_m": 0.01,
    "min_travel_deg": 3.0,
    # with camera poses AND intrinsics: the static-world test. A static point must move in the view by this
    # many pixels (or its depth change by tol_m) for a frame to tell "held" from "static" there ...
    "min_shift_px": 1.5,
    # ... and a stable region is held when at least this fraction of its telling pixels contradicts a static
    # world (a uniform surface agrees with both, so a held one's votes come from its edges and texture)
    "min_held_votes": 0.1,
    "min_telling_px": 20,  # fewer telling pixels in a region are no evidence (noise)
    # region edges for the static-world test: a depth step (m) or a colour step (0-255) to a neighbour
    "edge_m": 0.01,
    "edge_rgb": 48.0,
}


def _edges(depth: np.ndarray, rgb: np.ndarray, step_m: float, step_rgb: float) -> np.ndarray:
    """Pixels with a depth or colour step to their right or lower neighbour (both sides of the step)."""
    z = np.asarray(depth, np.float64)
    c = np.asarray(rgb, np.int16)
    out = np.zeros(z.shape, bool)
    for axis in (0, 1):
        dz = np.abs(np.diff(z, axis=axis)) > step_m
        dc = np.abs(np.diff(c, axis=axis)).max(axis=-1) > step_rgb
        step = dz | dc
        if axis == 0:
            out[:-1] |= step
            out[1:] |= step
        else:
            out[:, :-1] |= step
            out[:, 1:] |= step
    return out


def _travel(poses: np.ndarray, i: int, lo: int, hi: int) -> tuple[float, float]:
    """Largest translation (m) and rotation (degrees) of camera ``i`` relative to the frames ``lo:hi``."""
    p = np.asarray(poses[lo:hi], np.float64)
    ref = np.asarray(poses[i], np.float64)
    dist = float(np.linalg.norm(p[:, :3, 3] - ref[:3, 3], axis=1).max())
    cos = (np.einsum("nij,ij->n", p[:, :3, :3], ref[:3, :3]) - 1.0) / 2.0  # trace(R_j^T R_i) = 1 + 2 cos
    return dist, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max())


def _static_world_votes(
    z_i: np.ndarray,
    c_i: np.ndarray,
    z_j: np.ndarray,
    c_j: np.ndarray,
    j_from_i: np.ndarray,
    k: np.ndarray,
    tol_m: float,
    tol_rgb: float,
    min_shift_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of frame ``i``: whether frame ``j`` can tell held from static there, and whether it says held.

    Why: a pixel that stays put in the view while the camera moves is either carried with the camera (held)
    or a surface that looks the same from everywhere (a plain table slid over). Lifting the pixel with its
    depth, moving it by the cameras' relative motion and looking it up in frame ``j`` tests the static
    hypothesis directly: where a static point would have moved (by ``min_shift_px`` or ``tol_m``) and frame
    ``j`` does not show it there (nor anything nearer that hides it), the world is not static at that pixel.
    Where frame ``j`` looks alike at both places (a uniform surface) the pixel tells nothing. Tolerances widen
    by the local depth / colour gradient, so nearest-pixel lookup on slanted or textured surfaces does not
    vote "held".
    """
    h, w = z_i.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    u, v = u + 0.5, v + 0.5
    z = z_i.astype(np.float64)
    pts = np.stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z], axis=-1)
    moved = pts @ j_from_i[:3, :3].T + j_from_i[:3, 3]
    zj = moved[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uj = k[0, 0] * moved[..., 0] / zj + k[0, 2]
        vj = k[1, 1] * moved[..., 1] / zj + k[1, 2]
    inside = (z > 0) & (zj > 0) & (uj >= 0) & (uj < w) & (vj >= 0) & (vj < h)
    iu = np.clip(np.where(inside, uj, 0).astype(int), 0, w - 1)
    iv = np.clip(np.where(inside, vj, 0).astype(int), 0, h - 1)
    telling = inside & ((np.hypot(uj - u, vj - v) >= min_shift_px) | (np.abs(zj - z) >= tol_m))
    dz = np.maximum(np.abs(np.gradient(z_j.astype(np.float64), axis=0)), np.abs(np.gradient(z_j, axis=1)))
    cj = np.asarray(c_j, np.float64)
    dc = np.maximum(np.abs(np.gradient(cj, axis=0)), np.abs(np.gradient(cj, axis=1))).max(axis=-1)
    tol = tol_m + dz[iv, iu]
    seen = z_j[iv, iu]
    # something nearer than the static point where frame j looks: occluded there, which a static world allows
    telling &= ~(seen < zj - tol)
    # where frame j shows the same at both places (a uniform surface), the two hypotheses predict alike
    same_depth = np.abs(seen - z_j) < tol
    same_colour = np.abs(cj[iv, iu] - cj).max(axis=-1) < tol_rgb + dc[iv, iu]
    telling &= ~(same_depth & same_colour)
    depth_ok = np.abs(seen - zj) < tol
    colour_ok = np.abs(cj[iv, iu] - np.asarray(c_i, np.float64)).max(axis=-1) < tol_rgb + dc[iv, iu]
    return telling, telling & ~(depth_ok & colour_ok)


def _contradicting_static_world(
    i: int,
    lo: int,
    hi: int,
    depth: np.ndarray,
    rgb: np.ndarray,
    stable: np.ndarray,
    grip: np.ndarray,
    poses: np.ndarray,
    k: np.ndarray,
    tol_m: float,
    tol_rgb: float,
    min_shift_px: float,
    min_held_votes: float,
    min_telling_px: int,
    edge_m: float,
    edge_rgb: float,
) -> np.ndarray:
    """Frame ``i``'s stable regions whose telling pixels contradict a static world (vs frames ``lo``, ``hi - 1``).

    Regions are split at depth / colour edges: a held object and the table it was lifted from may both be
    stable and must be judged apart. They need not touch the gripper (the evidence is direct: a lifted
    drawer's far wall is held too). The stable edge pixels around a held region are added back to it.
    """
    regions = stable & ~_edges(depth[i], rgb[i], edge_m, edge_rgb)
    n, labels = cv2.connectedComponents(regions.astype(np.uint8), connectivity=8)
    telling = np.zeros(labels.shape, int)
    votes = np.zeros(labels.shape, int)
    for j in {lo, hi - 1} - {i}:
        j_from_i = np.linalg.inv(np.asarray(poses[j], np.float64)) @ np.asarray(poses[i], np.float64)
        tell, vote = _static_world_votes(depth[i], rgb[i], depth[j], rgb[j], j_from_i, k, tol_m, tol_rgb, min_shift_px)
        telling += tell & ~grip
        votes += vote & ~grip
    n_tell = np.bincount(labels.ravel(), telling.ravel(), minlength=n)
    n_vote = np.bincount(labels.ravel(), votes.ravel(), minlength=n)
    keep = (n_tell >= min_telling_px) & (n_vote >= min_held_votes * n_tell)
    keep[0] = False  # not a region: the unstable pixels and the edges
    held = keep[labels]
    return held | (cv2.dilate(held.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & stable)


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each maximal run of True in ``flags``."""
    f = np.r_[False, np.asarray(flags, bool), False]
    edges = np.flatnonzero(f[1:] != f[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def held_object_masks(
    depth: np.ndarray,
    rgb: np.ndarray,
    contact: np.ndarray,
    gripper: np.ndarray,
    *,
    tol_m: float = HELD_MASK_PARAMS["tol_m"],
    tol_rgb: float = HELD_MASK_PARAMS["tol_rgb"],
    min_stable: float = HELD_MASK_PARAMS["min_stable"],
    max_depth_m: float = HELD_MASK_PARAMS["max_depth_m"],
    min_frames: int = int(HELD_MASK_PARAMS["min_frames"]),
    window: int | None = int(HELD_MASK_PARAMS["window"]),
    min_motion: float = HELD_MASK_PARAMS["min_motion"],
    camera_poses: np.ndarray | None = None,
    min_travel_m: float = HELD_MASK_PARAMS["min_travel_m"],
    min_travel_deg: float = HELD_MASK_PARAMS["min_travel_deg"],
    intrinsics: np.ndarray | None = None,
    min_shift_px: float = HELD_MASK_PARAMS["min_shift_px"],
    min_held_votes: float = HELD_MASK_PARAMS["min_held_votes"],
    edge_m: float = HELD_MASK_PARAMS["edge_m"],
    edge_rgb: float = HELD_MASK_PARAMS["edge_rgb"],
    min_telling_px: int = int(HELD_MASK_PARAMS["min_telling_px"]),
) -> np.ndarray:
    """``bool (T, H, W)``: pixels of whatever the gripper holds, on the contact-rich frames of one episode.

    Why: under a contact-rich state both arms get ONE shared world perturbation and the object they hold
    moves with them, so in each wrist view it stays put like the gripper itself (the oracle renders it
    so). A rendered gripper model knows nothing of the object; the fixed-mount estimate does include it but
    also takes static scenery for gripper (a plain table under a pushing gripper: IoU 0.34 on push_block).
    Here, per run of contact-rich frames, a pixel is held when both its depth and its colour stay constant
    over the frames around it (``window`` each side, within the run; None: the whole run), it is near
    (within ``max_depth_m``), and its region touches the gripper: textured scenery slides through the view
    as the arms move, a held object does not. The window, not the whole run, because a pushed object is
    not rigidly held: it drifts against the fingers over a long push (IoU with the truth on contact-rich
    frames, push_block / lift_tray: 0.57 / 0.92 over the whole run, 0.59 / 0.945 with 5 frames).
    Where the arms stand still nothing tells a held object from scenery (push_block's remaining gap): a frame
    whose view changes on less than ``min_motion`` of its non-gripper pixels gets no held pixels. With
    ``camera_poses`` (``(T, 4, 4)``, the camera's pose from forward kinematics, as augment has them) the
    evidence is the camera's own travel over the window instead (``min_travel_m`` or ``min_travel_deg``):
    the view test fails where a pushed object fills the view, so that hardly any of it changes although the
    arms move (push_block). With ``intrinsics`` (3x3 K at the images' size) as well, a stable region is held
    only where it contradicts a static world (:func:`_contradicting_static_world`), what augment does: a
    slowly slid-over table looks the same in every frame but is where a static world puts it (contact-rich
    mask IoU vs the truth on augmented rows, mount masks / + held by stability and camera travel / + the
    static test: push_box 0.61 / 0.30 / 0.96, push_block 0.08 / 0.59 / 0.88, lift_drawer 0.14 / 0.68 / 0.93;
    never below the mount masks alone on the 7 tasks, benchmarks/results/nvs_quality_held.json).

    ``depth`` ``(T, H, W)`` metres, ``rgb`` ``(T, H, W, 3)`` uint8, ``contact`` ``(T,)`` the frames' contact-rich
    flags (those that get the shared perturbation), ``gripper`` ``(T, H, W)`` the gripper masks.
    """
    depth = np.asarray(depth, np.float32).reshape(np.shape(gripper))
    out = np.zeros(np.shape(gripper), bool)
    grow = np.ones((5, 5), np.uint8)
    static_test = intrinsics is not None and camera_poses is not None
    for start, stop in _runs(contact):
        if stop - start < min_frames:
            continue
        w = stop - start if window is None else window
        for i in range(start, stop):
            lo, hi = max(start, i - w), min(stop, i + w + 1)
            d = depth[lo:hi]
            c = np.asarray(rgb[lo:hi], np.int16)
            md = np.median(d, axis=0)
            mc = np.median(c, axis=0).astype(np.int16)
            agree = (np.abs(d - md) < tol_m) & (np.abs(c - mc).max(axis=-1) < tol_rgb)
            stable = (agree.mean(axis=0) >= min_stable) & (md > 0) & (md < max_depth_m)
            grip = cv2.dilate(np.asarray(gripper[i]).astype(np.uint8), grow).astype(bool)
            if camera_poses is not None:
                dist, deg = _travel(camera_poses, i, lo, hi)
                if dist < min_travel_m and deg < min_travel_deg:  # the camera stood still: no evidence
                    continue
            elif (~stable[~grip]).mean() < min_motion:  # the view barely changes: no evidence either way
                continue
            if static_test:
                out[i] = _contradicting_static_world(
                    i, lo, hi, depth, rgb, stable, grip, camera_poses, intrinsics, tol_m, tol_rgb, min_shift_px,
                    min_held_votes, min_telling_px, edge_m, edge_rgb,
                )  # fmt: skip
            else:  # stable regions touching the gripper
                _, labels = cv2.connectedComponents(stable.astype(np.uint8), connectivity=8)
                touching = np.unique(labels[grip & stable])
                out[i] = np.isin(labels, touching[touching > 0])
    return out


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (1.0 when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


# ------------------------------------------------------------------ rendered from the gripper model
# Gripper openings the rendered masks are made at; a frame takes the mask of the nearest rendered opening.
RENDER_OPENINGS = 21


def rendered_gripper_masks(env: Any, n_openings: int = RENDER_OPENINGS, settle_steps: int = 15) -> GripperMasks:
    """Per-arm masks of the gripper model, rendered at ``n_openings`` finger openings (the issue's render source).

    Why this beats the fixed-mount estimate where it can be used: a wrist camera is rigidly mounted, so the
    gripper's pixels depend only on how far the fingers are open, and the rig's own model says exactly which
    pixels those are. The estimate from stable depth cannot tell the gripper from scenery that stays put in
    the view (a table under a pushing gripper: IoU 0.34 on push_block). The fingers are driven to each
    commanded opening with the arms at home (nothing sits between a camera and its gripper there), and the
    opening they *reach* (``observation.state``'s gripper value) keys the mask.
    """
    env.reset(seed=0)
    action = np.asarray(env.home_action(), dtype=np.float64)
    grip = [7 * i + 6 for i in range(len(ARMS))]
    reached: list[float] = []
    masks: dict[str, list[np.ndarray]] = {arm: [] for arm in ARMS}
    depth: dict[str, list[np.ndarray]] = {arm: [] for arm in ARMS}
    for command in np.linspace(0.0, 1.0, n_openings):
        action[grip] = command
        for _ in range(settle_steps):
            env.step(action)
        state = env.joint_state()
        reached.append(float(np.mean(state[grip])))
        for arm in ARMS:
            masks[arm].append(render_gripper_mask(env, arm))
            depth[arm].append(env.render_camera(f"{arm}_wrist", depth=True)[..., 0])
    order = np.argsort(reached)
    centres = np.asarray(reached)[order]
    edges = np.r_[0.0, (centres[1:] + centres[:-1]) / 2, 1.0]
    out = {arm: np.stack(masks[arm])[order] for arm in ARMS}
    dep = {arm: np.where(out[arm], np.stack(depth[arm])[order], 0.0).astype(np.float32) for arm in ARMS}
    return GripperMasks(edges, out, "render", {arm: [1] * len(centres) for arm in ARMS}, depth=dep)


def sim_rig_env(profile: Any, image_size: int, task: str | None = None) -> Any | None:
    """A ``gym_dcoda`` env whose rig IS ``profile`` (same bases, mounts, intrinsics), or None when it is not.

    Only then may its gripper model stand in for the dataset's gripper: a user's own UR5e with another
    camera mount would get masks of the wrong pixels.
    """
    from ..robots.profile import profile_from_rig_description, profiles_equal

    try:
        import gym_dcoda
    except ImportError:  # the simulator is an optional part of an install
        return None
    if task is None:
        task = next(iter(gym_dcoda.TASKS))
    probe = gym_dcoda.make_env(
        task, wrist_size=int(profile.arm("left").wrist_camera.intrinsics["height"]), front_size=32, render_images=False
    )
    try:
        measured = profile_from_rig_description(probe.rig_description(), description=profile.description)
        same = not profiles_equal(profile, measured, atol=1e-6)
    finally:
        probe.close()
    if not same:
        return None
    return gym_dcoda.make_env(task, wrist_size=image_size, front_size=32, render_images=False)


GRIPPER_MASK_MODES = ("auto", "render", "mount", "hybrid", "none")
# Rendered masks per (profile, image size): one render sweep per process (train-model reads many datasets).
_RENDERED: dict[tuple[str, int], GripperMasks | None] = {}


@dataclass
class ContactAwareMasks:
    """The rendered gripper on contactless frames; on contact-rich ones also what the fixed mount holds still.

    Why: the render is exact for the gripper (median IoU 0.97-1.0 vs the simulator's segmentation on every
    task), where the fixed-mount estimate also takes scenery that stays put as the wrist moves, such as the
    table under a pushing gripper (push_block: 0.34), which a perturbed camera must see move. Under a
    shared contact-rich perturbation, though, whatever stays put while both arms hold something IS what
    moves with both cameras (a tray filling the view: estimate 0.99, render 0.29 on lift_tray's contact-rich
    frames). Measured, ``benchmarks/results/nvs_quality_hybrid.json``: see the README.
    """

    render: GripperMasks
    mount: GripperMasks
    source: str = "hybrid"

    def for_frames(
        self,
        arm: str,
        opening: np.ndarray | None,
        n: int,
        depth: np.ndarray | None = None,
        contact: np.ndarray | None = None,
    ) -> np.ndarray:
        """``bool (T, H, W)``; ``contact`` (``(T,)`` bool, None = none) marks the contact-rich frames."""
        return self.with_mount(arm, opening, n, depth=depth, contact=contact)[0]

    def with_mount(
        self,
        arm: str,
        opening: np.ndarray | None,
        n: int,
        depth: np.ndarray | None = None,
        contact: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(masks, fixed_mount)``: the frames' masks, and the fixed-mount estimate on every frame.

        The held-object masks grow from the fixed-mount estimate (what stays put while held), which is
        looked up once here for both uses.
        """
        mount = self.mount.for_frames(arm, opening, n)
        out = self.render.for_frames(arm, opening, n, depth=depth)
        if contact is not None and np.any(contact):
            out = out | (mount & np.asarray(contact, bool).reshape(n, 1, 1))
        return out, mount


def _rendered(profile: Any, image_size: int) -> GripperMasks | None:
    """The rig's rendered gripper masks, or None when ``profile`` is not the simulator's rig."""
    key = (json.dumps(profile.to_dict(), sort_keys=True), int(image_size))
    if key not in _RENDERED:
        env = sim_rig_env(profile, image_size)
        _RENDERED[key] = None
        if env is not None:
            try:
                _RENDERED[key] = rendered_gripper_masks(env)
            finally:
                env.close()
    return _RENDERED[key]


def gripper_masks_for(
    profile: Any,
    image_size: int,
    calib: Sequence[Any],
    has_depth: bool,
    mode: str = "auto",
    contact_aware: bool = False,
) -> GripperMasks | ContactAwareMasks | None:
    """The gripper masks a dataset's synthesis uses (``augment --gripper-masks``, ``train-model``).

    ``contact_aware``: the caller knows each frame's contact (augment; train-model with ``--gripper-masks
    hybrid`` or ``--held-object-masks``, which detect it), so it can use :class:`ContactAwareMasks`; otherwise
    a fixed mask per opening.

    ``auto``: with wrist depth, ``hybrid`` (for a contact-aware caller on the simulator's rig) or else the
    fixed-mount estimate (``calib``: the calibration episodes' ``ContactInputs``); without depth, the
    rendered gripper model when the rig is the simulator's (:func:`sim_rig_env`); else none (the
    synthesizers then treat gripper pixels as scenery).

    Why the estimate before the exact render where only one fixed mask can be had: under a contact-rich
    (shared) perturbation a grasped object moves with both cameras and must stay put in the image too. The
    fixed-mount estimate includes it (it stays put while held); the render is the gripper alone, so the
    object gets warped as scenery. Measured (benchmarks/results/nvs_quality.json, warp, 7 tasks): mount
    25.3 dB mean, render 24.7 (render better on push_block, +1.0, where the estimate takes the table for
    gripper; 2-3 dB worse on lift_tray and rope, where a held object fills the view). ``hybrid`` takes each
    where it is right.
    """
    from ..contacts.masks import estimate_masks

    if mode not in GRIPPER_MASK_MODES:
        raise ValueError(f"gripper masks must be one of {', '.join(GRIPPER_MASK_MODES)}, not {mode!r}")
    if mode == "hybrid" and not contact_aware:
        raise ValueError(
            "--gripper-masks hybrid needs each frame's contact; this caller has none: use auto (the fixed-mount "
            "estimate with depth), mount or render."
        )
    if mode in ("mount", "hybrid") and not has_depth:
        raise ValueError(
            f"--gripper-masks {mode} estimates masks from stable wrist depth, but the dataset has none. "
            "Use --gripper-masks none (or render, for the simulator's rig)."
        )
    # Render only where the mode reads it (a sweep of the simulator per rig and image size).
    needs_render = mode in ("render", "hybrid") or (mode == "auto" and (contact_aware or not has_depth))
    rendered = _rendered(profile, image_size) if needs_render else None
    if mode == "auto":
        if has_depth:
            mode = "hybrid" if contact_aware and rendered is not None else "mount"
        else:
            mode = "render" if rendered is not None else "none"
    if mode == "none":
        return None
    if rendered is None and mode in ("render", "hybrid"):
        raise ValueError(
            f"--gripper-masks {mode} needs a renderable gripper model, but robot profile {profile.name!r} is "
            "not the simulator's rig (gym_dcoda). Use --gripper-masks mount (needs wrist depth) or none."
        )
    if mode == "render":
        return rendered
    mount = estimate_masks(calib, source="depth", **MOUNT_MASK_PARAMS)
    return mount if mode == "mount" else ContactAwareMasks(rendered, mount)  # type: ignore[arg-type]
