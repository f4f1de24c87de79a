"""``warp``: training-free novel views by reprojecting the RGB-D source to the perturbed camera ``C T``.

Why this design (FACTS.md §7, measured in a plain UR5e + 2F-85 scene at 1-2 cm): depth reprojection with
the gripper pixels kept fixed and holes inpainted from the background reached 32.0 dB / 0.98 SSIM against
the true view, versus 24.8 dB for copying the source; reprojecting the gripper as scenery scored 18.1 dB,
worse than doing nothing, because the gripper moves WITH the camera. So:

1. the arm's gripper mask (simulator segmentation or the fixed-mount estimate, :mod:`.masks`), dilated by
   a pixel to drop anti-aliased gripper/scene mixtures, is excluded from reprojection;
2. the remaining source pixels are lifted with their depth, moved into the target camera
   (``X_t = T^-1 X_s``, since ``C' = C T``) and z-buffered into a target depth map;
3. ``method="backward"`` (default): one-pixel cracks of that depth map are closed and every target pixel
   samples the source bilinearly at its reprojection, kept only where the source depth there agrees
   (occlusion test) — sharper than splatting, no cracks; ``method="forward"`` splats the source colours
   directly (nearest pixel, z-buffer) and leaves cracks to the inpainting;
4. the gripper pixels are copied from the source unchanged; holes (disocclusions, out-of-view) are
   inpainted with OpenCV with the gripper itself in the inpainting mask, so that only background colours
   flow into them.

Two things in a bimanual scene are not static, and the warp can be told about them: under a shared
contact-rich translation the grasped object moves WITH both cameras (so simulator masks hold it fixed like
the gripper, ``fix_grasped_objects``), and the OTHER arm, seen in this arm's view, moves by its own
perturbation. ``part_labels`` / ``part_motions`` move such parts rigidly; for simulator batches
``sim_scene_motion=True`` derives them from the segmentation and the relabelled joints (on held-out
lift-ball episodes the other arm caused ~2/3 of the static warp's squared error, and moving it gains
~3 dB; see ``benchmarks/results/nvs_quality.json``).

RGB-only datasets cannot be warped: :class:`~.base.MissingDepthError` says so and points to ``dcoda``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from ..robots.poses import inverse
from .base import (
    Intrinsics,
    SynthesisBatch,
    SynthesisInputError,
    SynthesisResult,
    Synthesizer,
    SynthesizerConfig,
    register_synthesizer,
)
from .masks import segmentation_gripper_masks
from .oracle import sim_part_motion

WARP_METHODS = ("backward", "forward")
INPAINT_METHODS = {"telea": cv2.INPAINT_TELEA, "ns": cv2.INPAINT_NS}


@dataclass
class WarpConfig(SynthesizerConfig):
    """Reprojection settings; defaults measured with ``benchmarks/nvs_quality.py``."""

    # "backward": z-buffered target depth, then bilinear sampling of the source; "forward": colour splatting.
    method: str = "backward"
    # Pixels of dilation of the gripper mask before reprojection (drops gripper-coloured edge pixels).
    gripper_dilate_px: int = 1
    # Occlusion test of the backward warp: the source depth at the reprojected point must agree with the
    # point's depth within rel * depth + abs (m).
    depth_tolerance_rel: float = 0.03
    depth_tolerance_abs: float = 0.005
    # Crack closing of the target depth (backward): a hole with at least this many of its 8 neighbours
    # filled takes their largest depth; passes of it.
    crack_min_neighbours: int = 5
    crack_passes: int = 2
    # Hole filling: "telea" or "ns" (OpenCV inpainting, background pixels only), or "none" (holes black).
    inpaint: str = "telea"
    inpaint_radius: float = 3.0
    # Without a gripper mask (none supplied, no simulator) the gripper would be warped as scenery, which is
    # worse than not augmenting (FACTS.md §7): refuse unless this is switched off.
    require_gripper_mask: bool = True
    # Simulator masks: for a contact-rich frame (SimContext.object_shift != 0) the grasped object moves with
    # both cameras (one shared translation), so it is held fixed in the image too, like the gripper.
    fix_grasped_objects: bool = True
    # Simulator batches: move the parts of the scene that the perturbation moves (the OTHER arm, by its own
    # relabelled joints; grasped objects, by the shared translation) with their exact kinematic motion,
    # from the source view's segmentation (oracle.sim_part_motion). Off: the scene is assumed static,
    # which is all a real RGB-D dataset without part masks allows.
    sim_scene_motion: bool = False
    # Also produce the target depth map (SynthesisResult.depth), e.g. for the augmented dataset's depth frames.
    target_depth: bool = True
    # Depths at or below this (m) are treated as missing (sensor holes read as 0).
    min_depth: float = 1e-3

    def validate(self) -> None:
        if self.method not in WARP_METHODS:
            raise ValueError(f"warp method must be one of {WARP_METHODS}, got {self.method!r}")
        if self.inpaint not in (*INPAINT_METHODS, "none"):
            raise ValueError(f"inpaint must be one of {(*INPAINT_METHODS, 'none')}, got {self.inpaint!r}")


class WarpedView(NamedTuple):
    """One warped view: the image, which pixels are observed (not filled in), and the target depth."""

    image: np.ndarray
    valid: np.ndarray
    depth: np.ndarray | None


def _pixel_grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Continuous coordinates of the pixel centres (pixel ``j`` spans ``[j, j + 1)``, the rig's convention)."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return u + 0.5, v + 0.5


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    if px <= 0 or not mask.any():
        return mask
    k = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


_NEIGHBOURS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]


def _shift(a: np.ndarray, dy: int, dx: int, fill: float) -> np.ndarray:
    """``out[y, x] = a[y + dy, x + dx]`` (``fill`` outside)."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)] = a[
        max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)
    ]
    return out


def _close_cracks(
    depth: np.ndarray, labels: np.ndarray, min_neighbours: int, passes: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fill one-pixel cracks of a splatted depth map (holes surrounded by data) with the farthest neighbour.

    The farthest, because at an occlusion edge the crack belongs to the background (the foreground was
    splatted over it); the occlusion test of the backward warp rejects a wrong guess. Labels follow.
    """
    d, lab = depth.copy(), labels.copy()
    for _ in range(passes):
        hole = ~np.isfinite(d)
        if not hole.any():
            break
        count = np.zeros(d.shape, np.int32)
        best = np.full(d.shape, -np.inf)
        best_lab = np.zeros_like(lab)
        for dy, dx in _NEIGHBOURS:
            nd = _shift(d, dy, dx, np.inf)
            ok = np.isfinite(nd)
            count += ok
            better = ok & (nd > best)
            best = np.where(better, nd, best)
            best_lab = np.where(better, _shift(lab, dy, dx, 0), best_lab)
        fix = hole & (count >= min_neighbours)
        if not fix.any():
            break
        d[fix], lab[fix] = best[fix], best_lab[fix]
    return d, lab


def warp_view(
    rgb: np.ndarray,
    depth: np.ndarray,
    perturbation: np.ndarray,
    intr: Intrinsics,
    gripper: np.ndarray | None,
    cfg: WarpConfig | None = None,
    part_labels: np.ndarray | None = None,
    part_motions: np.ndarray | None = None,
) -> WarpedView:
    """Warp one RGB-D view to the camera ``C T``: ``(uint8 (H, W, 3) image, bool (H, W) valid, depth)``.

    ``valid`` is True where the output comes from observed content (reprojected scene or the fixed
    gripper), False where it was inpainted. ``depth`` (``float32 (H, W)`` m, or None unless
    ``cfg.target_depth``) is the target view's depth: reprojected, the gripper's own, holes inpainted from
    the background, so that an augmented dataset's depth frames agree with its RGB.

    Optional scene motion: ``part_labels`` ``int (H, W)`` assigns
    each source pixel a rigid part, ``part_motions`` ``(L, 4, 4)`` moves part ``l`` in the SOURCE camera
    frame (``X -> A_l X``; part 0 static, ``A_0 = I``): e.g. the other arm, which the other perturbation
    moves, or a grasped object under a shared translation.
    """
    cfg = cfg or WarpConfig()
    h, w = depth.shape
    u, v = _pixel_grid(h, w)
    grip = np.zeros((h, w), bool) if gripper is None else np.asarray(gripper, bool)
    grip_src = _dilate(grip, cfg.gripper_dilate_px)
    z = depth.astype(np.float64)
    scene = ~grip_src & np.isfinite(z) & (z > cfg.min_depth)
    t_inv = inverse(perturbation)
    if part_labels is None or part_motions is None or not np.any(part_labels):
        # no moving part in view: the one-transform path (label 0's motion is the identity)
        labels = np.zeros((h, w), np.int64)
        fwd = t_inv[None]  # (1, 4, 4): source camera -> target camera
    else:
        labels = np.asarray(part_labels, np.int64)
        fwd = t_inv[None] @ np.asarray(part_motions, np.float64)  # X_t = T^-1 A_l X_s

    # lift the scene pixels and move them into the target camera
    zs = z[scene]
    lab = labels[scene]
    pts = np.stack([(u[scene] - intr.cx) / intr.fx * zs, (v[scene] - intr.cy) / intr.fy * zs, zs], axis=1)
    rot, trans = fwd[lab, :3, :3], fwd[lab, :3, 3]
    # (fwd[0] rather than rot[0]: a view that is all gripper has no scene pixels to index)
    pt = np.einsum("nij,nj->ni", rot, pts) + trans if len(fwd) > 1 else pts @ fwd[0, :3, :3].T + fwd[0, :3, 3]
    zt = pt[:, 2]
    front = zt > cfg.min_depth
    zt_safe = np.where(front, zt, 1.0)
    jt = np.floor(intr.fx * pt[:, 0] / zt_safe + intr.cx).astype(np.int64)
    it = np.floor(intr.fy * pt[:, 1] / zt_safe + intr.cy).astype(np.int64)
    ok = front & (jt >= 0) & (jt < w) & (it >= 0) & (it < h)
    lin, zt, lab = (it * w + jt)[ok], zt[ok], lab[ok]
    order = np.argsort(-zt, kind="stable")  # far first: the nearest point is written last and wins
    zbuf = np.full(h * w, np.inf)
    zbuf[lin[order]] = zt[order]
    zbuf = zbuf.reshape(h, w)

    if cfg.method == "forward":
        out = np.zeros((h * w, 3), np.uint8)
        out[lin[order]] = rgb[scene][ok][order]
        out = out.reshape(h, w, 3)
        valid = np.isfinite(zbuf)
        zmap = zbuf
    else:
        tlab = np.zeros(h * w, np.int64)
        tlab[lin[order]] = lab[order]
        zmap, tlab = _close_cracks(zbuf, tlab.reshape(h, w), cfg.crack_min_neighbours, cfg.crack_passes)
        have = np.isfinite(zmap)
        zz = np.where(have, zmap, 1.0)
        xt = np.stack([(u - intr.cx) / intr.fx * zz, (v - intr.cy) / intr.fy * zz, zz], axis=-1)
        back = np.linalg.inv(fwd)  # target camera -> source camera, per part
        if len(back) > 1:
            xs = np.einsum("hwij,hwj->hwi", back[tlab, :3, :3], xt) + back[tlab, :3, 3]
        else:
            xs = xt @ back[0, :3, :3].T + back[0, :3, 3]
        zsrc = xs[..., 2]
        zsrc_safe = np.where(zsrc > cfg.min_depth, zsrc, 1.0)
        map_x = (intr.fx * xs[..., 0] / zsrc_safe + intr.cx - 0.5).astype(np.float32)
        map_y = (intr.fy * xs[..., 1] / zsrc_safe + intr.cy - 0.5).astype(np.float32)
        out = cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        d_at = cv2.remap(z.astype(np.float32), map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        g_at = cv2.remap(grip_src.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        inside = (map_x >= -0.5) & (map_x <= w - 0.5) & (map_y >= -0.5) & (map_y <= h - 0.5)
        agree = np.abs(d_at - zsrc) <= cfg.depth_tolerance_rel * zsrc + cfg.depth_tolerance_abs
        valid = have & (zsrc > cfg.min_depth) & inside & agree & (g_at == 0)
        if len(back) > 1:  # the sampled source pixel must belong to the part the target pixel was given
            l_at = cv2.remap(
                labels.astype(np.float32), map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            )
            valid &= l_at.astype(np.int64) == tlab

    valid = valid & ~grip
    out = np.where(valid[..., None], out, 0).astype(np.uint8)
    holes = ~valid & ~grip
    if cfg.inpaint != "none" and holes.any():
        # the gripper is part of the inpainting mask so that no gripper colour bleeds into the holes (a band
        # of it near the holes is not enough: filled gripper pixels would be used as sources, -0.2 dB)
        mask = (holes | grip).astype(np.uint8)
        if mask.all():
            out[:] = 0
        else:
            out = cv2.inpaint(out, mask, cfg.inpaint_radius, INPAINT_METHODS[cfg.inpaint])
    out[grip] = rgb[grip]
    tdepth = None
    if cfg.target_depth:
        tdepth = np.where(valid, zmap, 0.0).astype(np.float32)
        if holes.any() and not (holes | grip).all():
            tdepth = cv2.inpaint(tdepth, (holes | grip).astype(np.uint8), cfg.inpaint_radius, cv2.INPAINT_TELEA)
        tdepth[grip] = depth[grip]
    return WarpedView(out, valid | grip, tdepth)


@register_synthesizer("warp", WarpConfig)
class WarpSynthesizer(Synthesizer):
    """Depth reprojection with the gripper fixed and background-only hole filling (see the module docstring)."""

    needs_depth = True
    config: WarpConfig

    @property
    def uses_scene_motion(self) -> bool:
        return True

    def gripper_masks(self, batch: SynthesisBatch) -> dict[str, np.ndarray | None]:
        """Each arm's mask of the pixels that move with its camera: given, else the simulator's segmentation.

        Public because the learned synthesizers condition on this same warp and keep the same pixels fixed.
        """
        given = batch.gripper_masks or {}
        missing = [a for a in batch.arms if a not in given]
        masks: dict[str, np.ndarray | None] = {a: given[a] for a in batch.arms if a in given}
        if missing and batch.sim is not None:
            ctx = batch.sim
            moving = None
            if self.config.fix_grasped_objects and ctx.object_shift is not None:
                moving = np.any(np.asarray(ctx.object_shift) != 0, axis=1)
            seg = segmentation_gripper_masks(
                ctx.env, ctx.sim_state, missing, {a: ctx.camera(a) for a in missing}, moving, ctx.objects
            )
            masks.update(seg)
        elif missing and self.config.require_gripper_mask:
            raise SynthesisInputError(
                f"warp needs gripper masks for {missing}: the gripper moves with the wrist camera and must stay "
                "fixed in the image (warping it as scenery is worse than not augmenting, FACTS.md §7). Pass "
                "batch.gripper_masks (e.g. lerobot_dcoda.synthesis.masks.episode_gripper_masks from the episode's "
                "depth, or your own segmentation), a SimContext for simulator data, or set "
                "require_gripper_mask=False to warp without one."
            )
        for a in missing:
            masks.setdefault(a, None)
        return masks

    def _synthesize(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult:
        return self.warp_batch(batch, rng)

    def warp_batch(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult:
        """The warp of a checked batch (``__call__`` checks; the learned synthesizers call this directly on the
        batch they were given, whose checks their own ``__call__`` made)."""
        self.config.validate()
        assert batch.depth is not None  # checked by Synthesizer.check
        masks = self.gripper_masks(batch)
        labels, motions = batch.part_labels, batch.part_motions
        if labels is None and self.config.sim_scene_motion and batch.sim is not None:
            labels, motions = sim_part_motion(batch.sim, batch.arms)
        images: dict[str, np.ndarray] = {}
        valid: dict[str, np.ndarray] = {}
        depth: dict[str, np.ndarray] = {}
        for arm in batch.arms:
            src, dep, tp, k = batch.images[arm], batch.depth[arm], batch.perturbations[arm], batch.intrinsics[arm]
            m = masks[arm]
            outs = [
                warp_view(
                    src[i],
                    dep[i],
                    tp[i],
                    k,
                    None if m is None else m[i],
                    self.config,
                    None if labels is None else labels[arm][i],
                    None if motions is None else motions[arm][i],
                )
                for i in range(len(src))
            ]
            images[arm] = np.stack([o.image for o in outs])
            valid[arm] = np.stack([o.valid for o in outs])
            if self.config.target_depth:
                depth[arm] = np.stack([o.depth for o in outs])
        fill = {a: float(1.0 - valid[a].mean()) for a in batch.arms}
        return SynthesisResult(images=images, valid=valid, depth=depth or None, info={"inpainted_fraction": fill})
