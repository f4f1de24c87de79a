"""The other arm's motion in each wrist view, from the robot model alone (no segmentation, no simulator).

Why: in a D-CODA pair BOTH arms move (each camera by its perturbation, each arm's joints relabelled by IK),
so arm ``a``'s view of arm ``b`` changes by ``b``'s motion as well as by ``a``'s camera motion. Knowing both
perturbations at once is what the joint (coordinated) synthesis has over per-arm augmentation: the
simulator's exact version (``warp`` with ``sim_scene_motion``) gains up to ~3 dB where the other arm is in
view. This module makes the same correction on any RGB-D dataset whose robot model has link capsules
(:class:`~lerobot_dcoda.robots.geometry.ArmGeometry`): every source pixel is lifted with its depth, and a
point within ``margin`` of one of the other arm's capsules takes that link's rigid motion
``M = X(q') X(q)^-1`` (recorded joints ``q``, relabelled ``q'``), handed to the warp as ``part_labels`` /
``part_motions`` (:class:`~.base.SynthesisBatch`).

Only the OTHER arm is labelled: the own arm's wrist and gripper move with the camera (held fixed by the
gripper mask) and its upper links are out of a wrist camera's view. Points at the table top (within
``table_margin`` of the profile's ``table_height``) are never labelled: the table is static even where a
gripper presses on it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..robots.geometry import ArmGeometry
from ..robots.poses import inverse
from ..robots.profile import ProfileError, RobotProfile
from .base import Intrinsics

logger = logging.getLogger(__name__)

# --scene-motion of augment and train-model
SCENE_MOTION_MODES = ("auto", "kinematic", "none")


def check_scene_motion_mode(mode: str) -> None:
    if mode not in SCENE_MOTION_MODES:
        raise ValueError(f"--scene-motion must be one of {SCENE_MOTION_MODES}, got {mode!r}")


def resolve_scene_motion(mode: str, profile: RobotProfile | None, has_depth: bool) -> KinematicSceneMotion | None:
    """``--scene-motion``: the labeller, or None. ``auto`` is off (with a warning where the robot model cannot
    locate the other arm) where ``kinematic`` is an error: no depth, no single profile, no link capsules."""
    check_scene_motion_mode(mode)
    if mode == "none":
        return None
    problem = None
    if not has_depth:
        problem = "the dataset has no wrist depth to lift the views with"
    elif profile is None:
        problem = "the datasets use different robot profiles"
    else:
        try:
            return KinematicSceneMotion(profile)
        except (ProfileError, ValueError) as e:
            if mode == "kinematic":
                raise
            problem = str(e)
    if mode == "kinematic":
        raise ValueError(f"--scene-motion kinematic: {problem}; use --scene-motion auto (off here) or none")
    if has_depth:  # without depth auto is simply a no-op
        logger.warning("scene motion off (--scene-motion auto): %s", problem)
    return None


class KinematicSceneMotion:
    """Part labels / motions of the other arm in each arm's view, for batches of a :class:`RobotProfile` rig."""

    def __init__(
        self, profile: RobotProfile, margin: float = 0.01, tool_radius: float = 0.045, table_margin: float = 0.005
    ) -> None:
        if len(profile.arms) != 2:
            raise ValueError(f"scene motion needs a two-arm profile, {profile.name!r} has {len(profile.arms)} arm(s)")
        self.profile = profile
        self.margin = float(margin)
        self.table_top = float(profile.table_height) + float(table_margin)
        self.geometry = {a.name: ArmGeometry(a, profile.resolve_model_path(a), tool_radius) for a in profile.arms}

    def other(self, arm: str) -> str:
        return next(a for a in self.geometry if a != arm)

    def __call__(
        self,
        depth: Mapping[str, np.ndarray],
        intrinsics: Mapping[str, object],
        camera_poses: Mapping[str, np.ndarray],
        joints: Mapping[str, np.ndarray],
        target_joints: Mapping[str, np.ndarray],
        gripper_masks: Mapping[str, np.ndarray | None] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Per arm: labels ``int (B, H, W)`` (0 static scene, ``1 + k`` link ``k`` of the other arm) and motions
        ``(B, L, 4, 4)`` in that arm's SOURCE camera frame.

        ``depth[arm]`` ``(B, H, W)`` metres; ``camera_poses[arm]`` the source wrist-camera poses ``C``
        ``(B, 4, 4)`` (world, OpenCV axes); ``joints`` / ``target_joints`` each arm's recorded / relabelled
        joints ``(B, n)`` in profile order; ``gripper_masks`` the pixels held fixed (never labelled).
        """
        labels: dict[str, np.ndarray] = {}
        motions: dict[str, np.ndarray] = {}
        for arm in self.geometry:
            b = self.other(arm)
            geo = self.geometry[b]
            d = np.asarray(depth[arm], np.float64)
            n, h, w = d.shape
            k = Intrinsics.from_any(intrinsics[arm], w, h).scaled_to(w, h)  # type: ignore[arg-type]
            cam = np.asarray(camera_poses[arm], np.float64)
            before, shapes = geo.posed(joints[b])  # (B, L-1, 4, 4) and the capsules at the recorded joints
            after = geo.body_poses(target_joints[b])
            world = after @ inverse(before)
            world = np.concatenate([np.tile(np.eye(4), (n, 1, 1, 1)), world], axis=1)  # label 0: static
            motions[arm] = inverse(cam)[:, None] @ world @ cam[:, None]
            v, u = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
            x = (u - k.cx) / k.fx
            y = (v - k.cy) / k.fy
            pts_cam = np.stack([x[None] * d, y[None] * d, d], axis=-1).reshape(n, h * w, 3)
            pts = pts_cam @ cam[:, :3, :3].transpose(0, 2, 1) + cam[:, None, :3, 3]
            lab = np.zeros((n, h * w), np.int64)
            ok = np.isfinite(d).reshape(n, -1) & (d.reshape(n, -1) > 1e-3) & (pts[..., 2] > self.table_top)
            for i in range(n):  # one frame at a time: (P, G, 3) temporaries stay a few MB
                dist = shapes.take(i).distance(pts[i : i + 1])[0]  # (P, G)
                near = dist.argmin(axis=-1)
                hit = (dist[np.arange(len(near)), near] <= self.margin) & ok[i]
                lab[i, hit] = shapes.body[near[hit]] + 1
            lab = lab.reshape(n, h, w)
            grip = None if gripper_masks is None else gripper_masks.get(arm)
            if grip is not None:
                lab[np.broadcast_to(np.asarray(grip, bool), lab.shape)] = 0
            labels[arm] = lab.astype(np.int64)
        return labels, motions

    def for_relabel(
        self,
        relabel: Any,
        rows: np.ndarray,
        state: np.ndarray,
        depth: Mapping[str, np.ndarray],
        intrinsics: Mapping[str, object],
        gripper_masks: Mapping[str, np.ndarray | None] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """:meth:`__call__` for the augmented ``rows`` of an episode after
        :func:`~lerobot_dcoda.perturb.relabel.relabel_episode` (``relabel``; ``state`` the recorded
        ``observation.state`` rows of the whole episode, ``depth`` already the rows')."""
        arms = self.profile.arms
        return self(
            depth,
            intrinsics,
            {a.name: relabel.source_camera_pose[a.name][rows] for a in arms},
            {a.name: np.asarray(state)[rows][:, a.state_indices] for a in arms},
            {a.name: relabel.state[rows][:, a.state_indices] for a in arms},
            gripper_masks,
        )
