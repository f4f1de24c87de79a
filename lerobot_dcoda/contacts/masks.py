"""Gripper masks without SAM2: the wrist-mounted gripper occupies the same pixels in every frame.

The paper (§III-B) segments the grippers with SAM2 and tracks them through each trajectory. SAM2
weights cannot be obtained offline, but a wrist camera is rigidly mounted on the gripper, so the
gripper's image depends only on how far its fingers are open (FACTS.md §7: it fills a large part of
the view and does not move in it). We therefore estimate, once per dataset, one mask per arm and per
gripper-opening bin from the images themselves: a pixel is "gripper" if its value is the same in
almost every frame of that bin, while the scene behind it changes as the arm moves.

* From depth (preferred): the pixel's depth stays within ``tol_m`` of its median in at least
  ``min_stable`` of the frames, and that median is near the camera (``max_depth_m``). A plain depth
  threshold would be a poor mask (the gripper spans ~5-20 cm, the scene can be nearer, FACTS §7).
* From RGB only: the pixel's colour stays within ``tol_rgb`` of its median. Colour is less stable
  than depth (fixed world lights shade the gripper differently as the arm turns), so the fraction
  required is lower.

Both keep only connected regions that touch the image border (the gripper enters the view from
the edge) and are at least ``min_area`` of the image.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import cv2
import numpy as np

from .base import ARMS, ContactInputError, ContactInputs, ContactMethod

# Gripper-opening bins (0 = open, 1 = closed): open, closing, closed.
DEFAULT_BIN_EDGES: tuple[float, ...] = (0.0, 0.3, 0.7, 1.0)


@dataclass
class GripperMasks:
    """Per-arm gripper masks, one per gripper-opening bin: ``masks[arm]`` is ``bool (B, H, W)``."""

    bin_edges: np.ndarray
    masks: dict[str, np.ndarray]
    source: str  # "depth", "rgb", "render" or "given"
    frames_per_bin: dict[str, list[int]]
    # Rendered masks: the gripper's own depth ``float (B, H, W)`` per bin, so that a frame's mask can drop
    # gripper pixels hidden behind something nearer (an object pushed against the fingers).
    depth: dict[str, np.ndarray] | None = None
    # A pixel is the gripper's when the frame's depth is within this of the gripper's own (metres).
    depth_tol_m: float = 0.01

    def bin_of(self, opening: np.ndarray | None, n: int) -> np.ndarray:
        """Bin index of each frame's gripper opening (bin 0 for every frame without a gripper)."""
        if opening is None:
            return np.zeros(n, dtype=int)
        inner = self.bin_edges[1:-1]
        return np.searchsorted(inner, np.asarray(opening, dtype=float), side="right")

    def for_frames(self, arm: str, opening: np.ndarray | None, n: int, depth: np.ndarray | None = None) -> np.ndarray:
        """``bool (T, H, W)``: the mask of each frame, chosen by that frame's gripper opening.

        ``depth`` (the frames' wrist depth, ``(T, H, W)`` metres) refines rendered masks to the gripper
        pixels actually seen: where the frame is nearer than the gripper, something occludes it.
        """
        b = self.bin_of(opening, n)
        out = self.masks[arm][b]
        if self.depth is not None and depth is not None:
            d = np.asarray(depth, np.float32).reshape(out.shape)
            out = out & (d > self.depth[arm][b] - self.depth_tol_m)
        return out

    def with_mount(
        self,
        arm: str,
        opening: np.ndarray | None,
        n: int,
        depth: np.ndarray | None = None,
        contact: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(masks, fixed_mount)``: the frames' masks and the part of them that stays put with the mount.

        The call every gripper-mask kind answers alike (augment's); held-object masks grow from the second.
        One mask per opening ignores ``contact`` (``synthesis.masks.ContactAwareMasks`` reads it), and both
        parts are the same array.
        """
        out = self.for_frames(arm, opening, n, depth=depth)
        return out, out

    @classmethod
    def constant(cls, masks: dict[str, np.ndarray]) -> GripperMasks:
        """Masks given by the user (one ``(H, W)`` per arm, e.g. from SAM2 or a CAD render), for every opening."""
        m = {arm: np.asarray(masks[arm], bool)[None] for arm in ARMS}
        return cls(np.array([0.0, 1.0]), m, "given", {arm: [0] for arm in ARMS})


def _border_components(mask: np.ndarray, min_area: float) -> np.ndarray:
    """Keep the connected regions of ``mask`` that touch the image border and are not tiny."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    h, w = mask.shape
    keep = np.zeros(n, bool)
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        touches = x == 0 or y == 0 or x + bw == w or y + bh == h
        keep[i] = touches and area >= min_area * h * w
    out = keep[labels]
    # close pinholes left by noise inside the gripper
    return cv2.morphologyEx(out.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)


def _subsample(idx: np.ndarray, max_frames: int) -> np.ndarray:
    if len(idx) <= max_frames:
        return idx
    return idx[np.linspace(0, len(idx) - 1, max_frames).round().astype(int)]


def estimate_masks(
    episodes: Sequence[ContactInputs],
    *,
    source: str = "auto",
    bin_edges: Sequence[float] = DEFAULT_BIN_EDGES,
    min_frames_per_bin: int = 8,
    max_frames_per_bin: int = 400,
    tol_m: float = 0.003,
    max_depth_m: float = 0.25,
    tol_rgb: float = 12.0,
    min_stable: float | None = None,
    min_area: float = 0.005,
) -> GripperMasks:
    """Estimate the gripper masks of a dataset from its wrist images (see the module docstring).

    ``source="auto"`` uses depth when every episode has it, RGB otherwise. Bins with fewer than
    ``min_frames_per_bin`` frames borrow the mask of the nearest well-populated bin.
    """
    if not episodes:
        raise ContactInputError("Gripper masks need at least one episode.")
    has_depth = all(ep.depth is not None for ep in episodes)
    if source == "auto":
        source = "depth" if has_depth else "rgb"
    if source == "depth" and not has_depth:
        raise ContactInputError("Depth-based gripper masks need wrist depth in every episode; use source='rgb'.")
    if source not in ("depth", "rgb"):
        raise ValueError(f"source must be 'auto', 'depth' or 'rgb', not {source!r}.")
    if source == "rgb" and any(ep.rgb is None for ep in episodes):
        raise ContactInputError("RGB-based gripper masks need the wrist RGB images.")
    stable_frac = min_stable if min_stable is not None else (0.9 if source == "depth" else 0.7)
    edges = np.asarray(bin_edges, dtype=float)
    n_bins = len(edges) - 1
    out: dict[str, np.ndarray] = {}
    counts: dict[str, list[int]] = {}
    for arm in ARMS:
        images = [(ep.depth if source == "depth" else ep.rgb)[arm] for ep in episodes]  # type: ignore[index]
        openings = []
        for ep in episodes:
            g = ep.gripper(arm)
            openings.append(np.zeros(len(ep)) if g is None else g)
        opening = np.concatenate(openings)
        bins = np.searchsorted(edges[1:-1], opening, side="right")
        offsets = np.cumsum([0] + [len(x) for x in images])
        h, w = images[0].shape[1:3]
        masks = np.zeros((n_bins, h, w), bool)
        filled = np.zeros(n_bins, bool)
        counts[arm] = [int(np.sum(bins == b)) for b in range(n_bins)]
        for b in range(n_bins):
            idx = np.flatnonzero(bins == b)
            if len(idx) < min_frames_per_bin:
                continue
            idx = _subsample(idx, max_frames_per_bin)
            ep_of = np.searchsorted(offsets, idx, side="right") - 1
            stack = np.stack([images[e][i - offsets[e]] for e, i in zip(ep_of, idx, strict=True)]).astype(np.float32)
            med = np.median(stack, axis=0)
            if source == "depth":
                stable = (np.abs(stack - med) < tol_m).mean(axis=0)
                raw = (stable >= stable_frac) & (med < max_depth_m) & (med > 0)
            else:
                stable = (np.abs(stack - med).max(axis=-1) < tol_rgb).mean(axis=0)
                raw = stable >= stable_frac
            masks[b] = _border_components(raw, min_area)
            filled[b] = masks[b].any()
        if not filled.any():
            raise ContactInputError(
                f"Could not find a static gripper region in the {arm} wrist images (no pixel is stable across "
                "frames). Pass gripper masks explicitly (GripperMasks.constant) or use the 'proprio' method."
            )
        for b in np.flatnonzero(~filled):
            nearest = np.flatnonzero(filled)[np.argmin(np.abs(np.flatnonzero(filled) - b))]
            masks[b] = masks[nearest]
        out[arm] = masks
    return GripperMasks(edges, out, source, counts)


class MaskedContactMethod(ContactMethod):
    """A method that looks at pixels next to the gripper: calibrates the fixed-mount masks once per dataset.

    Subclasses are dataclasses with fields ``masks: GripperMasks | None`` (given masks skip the
    calibration) and ``mask_params: dict`` (keywords of :func:`estimate_masks`), and say which images the
    masks come from in ``mask_source``.
    """

    mask_source: ClassVar[str] = "depth"
    masks: GripperMasks | None
    mask_params: dict[str, Any]

    def fit(self, episodes: Sequence[ContactInputs]) -> Self:
        if self.masks is None:
            for ep in episodes:
                self.check(ep)
            self.masks = estimate_masks(episodes, source=self.mask_source, **self.mask_params)
        return self
