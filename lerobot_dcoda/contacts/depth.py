"""The paper's depth-based contact detector, with gripper masks estimated from the images.

D-CODA §III-B: "If depth images from the wrist cameras are available, we use them in conjunction
with the [gripper] masks to detect contact events using z-score filtering, depth thresholding, and
mask filling." Per frame and arm, as in the reference description (FACTS.md §2):

1. take the depths under the gripper mask and drop outliers with a z-score filter (``|z| < 2.2``;
   mask edges bleed into the background);
2. keep depths below ``max_depth_m`` (0.15 m) and take their maximum: the depth of the farthest
   gripper point, i.e. the fingertips;
3. fill the mask (its convex hull: the space enclosed by the fingers and the mount) and drop the
   gripper itself, leaving the region where a grasped or pushed object appears;
4. the frame is contact-rich if more than ``min_pixels`` pixels of that region are nearer than the
   fingertips (the reference uses 1000 pixels; here the count is a fraction of the image so it holds
   at any resolution, and its default was chosen by measurement, ``benchmarks/contacts.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .base import ARMS, ContactInputs, ContactResult, register_method
from .masks import GripperMasks, MaskedContactMethod
from .temporal import debounce


def fill_mask(mask: np.ndarray) -> np.ndarray:
    """The convex hull of a mask: the gripper plus the space its fingers enclose."""
    pts = cv2.findNonZero(mask.astype(np.uint8))
    out = np.zeros(mask.shape, np.uint8)
    if pts is None:
        return out.astype(bool)
    cv2.fillConvexPoly(out, cv2.convexHull(pts), 1)
    return out.astype(bool)


def gripper_moving(opening: np.ndarray | None, n: int, tol: float) -> np.ndarray:
    """Frames whose fingers move (opening changes by more than ``tol`` to a neighbouring frame).

    The masks are estimated per opening bin from frames where the fingers stand still; while they
    close or open, their pixels are in neither bin's mask, so the image tests have no valid mask.
    """
    if opening is None or n < 2:
        return np.zeros(n, bool)
    g = np.asarray(opening, float)
    return (np.abs(np.diff(g, prepend=g[0])) > tol) | (np.abs(np.diff(g, append=g[-1])) > tol)


def zscore_keep(values: np.ndarray, z_max: float) -> np.ndarray:
    """Boolean keep-mask of ``values`` within ``z_max`` standard deviations of their mean."""
    if values.size < 2:
        return np.ones(values.shape, bool)
    std = values.std()
    if std == 0:
        return np.ones(values.shape, bool)
    return np.abs(values - values.mean()) < z_max * std


@register_method("depth")
@dataclass
class DepthContacts(MaskedContactMethod):
    """Paper's depth method (see the module docstring); masks from :func:`estimate_masks` unless given."""

    z_max: float = 2.2
    max_depth_m: float = 0.15
    margin_m: float = 0.0  # added to the fingertip depth: > 0 also counts objects just beyond the tips
    # fraction of the image; the reference's 1000 px is 0.061 at 128 x 128. Measured mean F1 over the 7
    # tasks: 0.01 -> 0.32, 0.035 -> 0.25, 0.061 -> 0.23 (lift ball 0.97 / 1.00 / 0.97, drawer 0.75 / 0.29 / 0.20)
    min_pixels: float = 0.01
    exclude_px: int = 2  # pixels around the gripper mask not counted (edge noise)
    min_run: int = 1  # debounce: drop contact / gap runs shorter than this many frames
    moving_tol: float = 0.02  # gripper-opening change per frame above which a frame's mask is unknown
    masks: GripperMasks | None = None
    mask_params: dict = field(default_factory=dict)

    needs = frozenset({"state", "depth"})

    def region_score(self, depth: np.ndarray, mask: np.ndarray, region: np.ndarray) -> np.ndarray:
        """Fraction of the image inside ``region`` nearer than the fingertips, for a stack ``(T, H, W)``."""
        n, h, w = depth.shape
        out = np.zeros(n)
        vals_all = depth[:, mask]
        for t in range(n):
            vals = vals_all[t]
            vals = vals[(vals > 0) & zscore_keep(vals, self.z_max)]
            vals = vals[vals < self.max_depth_m]
            if vals.size == 0:
                continue
            tip = float(vals.max()) + self.margin_m
            d = depth[t][region]
            out[t] = np.count_nonzero((d > 0) & (d < tip)) / (h * w)
        return out

    def detect(self, episode: ContactInputs) -> ContactResult:
        self.check(episode)
        if self.masks is None:
            self.fit([episode])
        assert self.masks is not None and episode.depth is not None
        n = len(episode)
        score = np.zeros((n, 2))
        kernel = np.ones((2 * self.exclude_px + 1,) * 2, np.uint8)
        for a, arm in enumerate(ARMS):
            bins = self.masks.bin_of(episode.gripper(arm), n)
            depth = episode.depth[arm]
            for b in np.unique(bins):
                mask = self.masks.masks[arm][b]
                region = fill_mask(mask) & ~cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)
                sel = np.flatnonzero(bins == b)
                score[sel, a] = self.region_score(depth[sel], mask, region)
        for a, arm in enumerate(ARMS):
            score[gripper_moving(episode.gripper(arm), n, self.moving_tol), a] = 0.0
        flags = score > self.min_pixels
        flags = np.stack([debounce(flags[:, a], self.min_run) for a in range(2)], axis=1)
        return ContactResult(flags, self.name, score)


@register_method("depth_boundary")
@dataclass
class DepthBoundaryContacts(MaskedContactMethod):
    """Contact where the scene meets the gripper at the gripper's own depth (a variant of the paper's test).

    The paper's test asks whether something is *between* the fingers and nearer than the fingertips,
    which fits grasps but not pushes or open-fingered squeezes. Touching means the object's surface
    is where the gripper's surface is, so here we look at a thin ring of ``ring_px`` pixels just
    outside the gripper mask and count the pixels whose depth lies within ``tol_m`` of the gripper
    depths next to them (the local min/max of the masked depth). Free space behind the gripper is
    centimetres farther; an object pressed against a finger continues its depth across the
    silhouette. Same masks, same z-score-free inputs; ``min_pixels`` is a fraction of the image.
    Defaults measured in ``benchmarks/contacts.py`` (4 mm matches the depth quantisation of ~1 mm
    at 6 cm plus the finger pads' thickness). Frames whose fingers are moving get no image evidence
    (:func:`gripper_moving`): no mask fits them, and scoring them anyway gave false contacts on every
    closing gripper (measured: dual_push_buttons precision 0.37 -> 0.56).

    ``min_pixels = 0.006`` (~100 px at 128 x 128) was chosen on 5 episodes per task (seeds 0-4) and
    checked on 3 held-out ones (seeds 1000-1002): 0.0055-0.0065 keeps lift ball, lift tray, rope,
    lift drawer and push buttons at F1 >= 0.95 on both sets. Push buttons is the tight one (its
    contact frames score 0.006-0.007, the approach 0.0045-0.0055); 0.005 loses it (F1 0.63-0.72).
    """

    tol_m: float = 0.004
    ring_px: int = 3
    min_pixels: float = 0.006
    min_run: int = 1
    moving_tol: float = 0.02  # gripper-opening change per frame above which a frame's mask is unknown
    masks: GripperMasks | None = None
    mask_params: dict = field(default_factory=lambda: {"min_stable": 0.7})

    needs = frozenset({"state", "depth"})

    def boundary_pixels(self, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """``bool (T, H, W)``: ring pixels around ``mask`` continuing the gripper's depth."""
        k = np.ones((2 * self.ring_px + 1,) * 2, np.uint8)
        ring = cv2.dilate(mask.astype(np.uint8), k).astype(bool) & ~mask
        out = np.zeros(depth.shape, bool)
        for t, d in enumerate(depth):
            d = d.astype(np.float32)
            gmax = cv2.dilate(np.where(mask, d, 0).astype(np.float32), k)
            gmin = -cv2.dilate(np.where(mask, -d, -1e3).astype(np.float32), k)
            out[t] = ring & (d > 0) & (d > gmin - self.tol_m) & (d < gmax + self.tol_m)
        return out

    def boundary_score(self, depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Fraction of the image in the ring around ``mask`` continuing the gripper's depth, per frame."""
        return self.boundary_pixels(depth, mask).reshape(len(depth), -1).mean(axis=1)

    def detect(self, episode: ContactInputs) -> ContactResult:
        self.check(episode)
        if self.masks is None:
            self.fit([episode])
        assert self.masks is not None and episode.depth is not None
        n = len(episode)
        score = np.zeros((n, 2))
        for a, arm in enumerate(ARMS):
            bins = self.masks.bin_of(episode.gripper(arm), n)
            for b in np.unique(bins):
                sel = np.flatnonzero(bins == b)
                score[sel, a] = self.boundary_score(episode.depth[arm][sel], self.masks.masks[arm][b])
        for a, arm in enumerate(ARMS):
            score[gripper_moving(episode.gripper(arm), n, self.moving_tol), a] = 0.0
        flags = score > self.min_pixels
        flags = np.stack([debounce(flags[:, a], self.min_run) for a in range(2)], axis=1)
        return ContactResult(flags, self.name, score)


@register_method("comotion")
@dataclass
class CoMotionContacts(MaskedContactMethod):
    """Contact as an object that moves rigidly with the gripper: static next to it while the arm moves.

    A pushed or carried object keeps its place in the wrist view (the camera moves with the
    gripper), while anything merely nearby shifts as the arm moves. Per frame and arm: among the
    non-gripper pixels within ``ring_px`` of the gripper mask that are nearer than ``near_m``, the
    fraction whose depth changed by less than ``tol_m`` since the previous frame; contact if above
    ``min_static`` while some arm joint moved more than ``min_joint_step`` rad (an arm at rest sees
    everything static). Not in the paper; it is the cue that sees pushes with closed fingers,
    where the contact itself is hidden behind the gripper (measured: push box F1 0.78, push block
    0.86 alone). Frames with moving fingers get no evidence (no mask fits them).
    """

    ring_px: int = 12
    near_m: float = 0.3
    tol_m: float = 0.0015
    min_static: float = 0.8
    min_joint_step: float = 0.002
    moving_tol: float = 0.02
    masks: GripperMasks | None = None
    mask_params: dict = field(default_factory=lambda: {"min_stable": 0.7})

    needs = frozenset({"state", "depth"})

    def detect(self, episode: ContactInputs) -> ContactResult:
        self.check(episode)
        if self.masks is None:
            self.fit([episode])
        assert self.masks is not None and episode.depth is not None
        n = len(episode)
        score = np.zeros((n, 2))
        flags = np.zeros((n, 2), bool)
        k = np.ones((2 * self.ring_px + 1,) * 2, np.uint8)
        for a, arm in enumerate(ARMS):
            masks = self.masks.for_frames(arm, episode.gripper(arm), n)
            depth = episode.depth[arm]
            q = episode.state[:, episode.arms[arm].state_joints]
            step = np.r_[0.0, np.abs(np.diff(q, axis=0)).max(axis=1)] if n > 1 else np.zeros(n)
            for t in range(1, n):
                ring = cv2.dilate(masks[t].astype(np.uint8), k).astype(bool) & ~masks[t]
                near = ring & (depth[t] > 0) & (depth[t] < self.near_m)
                if ring.any():
                    static = near & (np.abs(depth[t] - depth[t - 1]) < self.tol_m)
                    score[t, a] = np.count_nonzero(static) / np.count_nonzero(ring)
            score[gripper_moving(episode.gripper(arm), n, self.moving_tol), a] = 0.0
            flags[:, a] = (score[:, a] > self.min_static) & (step > self.min_joint_step)
        return ContactResult(flags, self.name, score)
