"""Training data for the synthesis model, from ordinary LeRobot datasets (issue 4 item 2).

A pair is two timesteps ``t`` (source) and ``t + δ`` (target) of ONE episode, ``δ ∈ ±[δ_min, δ_max]``, both arms
from the same pair of timesteps, with the camera-frame pose change ``Δp^a = C_a(t)^-1 C_a(t+δ)`` from FK of the
recorded joints through the robot profile (no simulator ground truth is needed: this works on a user's real
data). When the dataset has wrist depth, the source is reprojected to the target pose with the gripper kept
fixed (the ``warp`` synthesizer's geometry, masks from the fixed wrist mount) and that warp becomes the
denoiser's conditioning.

Episodes are held out per dataset (the last ``holdout_episodes`` of each), never by frame, so validation
figures are not flattered by near-duplicate neighbouring frames.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..synthesis.base import ARMS

logger = logging.getLogger(__name__)


class NotEnoughDataError(ValueError):
    """The datasets hold too few episodes / frames to train (and validate) a model."""


@dataclass
class WristFrames:
    """Every wrist frame of the training datasets, stacked (frame-major) with its episode bookkeeping."""

    rgb: dict[str, np.ndarray]  # arm -> uint8 (N, H, W, 3)
    depth: dict[str, np.ndarray] | None  # arm -> float32 (N, H, W) metres
    camera: dict[str, np.ndarray]  # arm -> (N, 4, 4) camera-to-world from FK
    masks: dict[str, np.ndarray]  # arm -> bool (N, H, W) gripper mask (fixed wrist mount)
    episode: np.ndarray  # (N,) global episode id (unique across datasets)
    holdout: np.ndarray  # (N,) bool: frame of a held-out episode
    dataset: np.ndarray  # (N,) index into ``sources``: which dataset the frame came from
    intrinsics: dict[str, dict[str, float]]
    robot_types: list[str] = field(default_factory=list)
    sources: list[dict] = field(default_factory=list)
    joints: dict[str, np.ndarray] | None = None  # arm -> (N, n) recorded joints (profile order)
    profile: Any = None  # the RobotProfile of every dataset (None when they differ)

    def __len__(self) -> int:
        return len(self.episode)

    @property
    def image_size(self) -> tuple[int, int]:
        return tuple(self.rgb[ARMS[0]].shape[1:3])  # type: ignore[return-value]


def load_frames(
    datasets: list[tuple[str, str | None]],
    *,
    holdout_episodes: int = 1,
    min_train_episodes: int = 1,
    robot_profile: str | None = None,
    max_episodes: int | None = None,
    gripper_masks: str = "auto",
    held_object_masks: bool = False,
    contact_method: str = "hybrid",
) -> WristFrames:
    """Decode the wrist cameras (and depth) of every episode of ``datasets`` (``(repo_id, root)`` pairs).

    ``gripper_masks="hybrid"`` / ``held_object_masks``: the masks augment samples with, so that the denoiser
    trains on the conditioning it will see. Both need each frame's contact, detected here with
    ``contact_method`` as augment detects it (its default, hybrid): the rendered gripper on contactless frames,
    plus the fixed mount's estimate and (with ``held_object_masks``) whatever the grippers hold on the
    contact-rich ones. Between the frames of a pair a held object moves with the gripper, so keeping it fixed
    in the warp is also what the target frame shows.
    """
    from ..contacts import get_method
    from ..contacts.base import ContactInputs
    from ..dataset.reader import open_source
    from ..robots.kinematics import BimanualKinematics
    from ..robots.profile import profile_for_robot_type
    from ..synthesis.base import Intrinsics
    from ..synthesis.masks import gripper_masks_for
    from ..synthesis.masks import held_object_masks as held_masks

    contact_aware = gripper_masks == "hybrid" or held_object_masks
    rgb: dict[str, list] = {a: [] for a in ARMS}
    depth: dict[str, list] = {a: [] for a in ARMS}
    cam: dict[str, list] = {a: [] for a in ARMS}
    masks: dict[str, list] = {a: [] for a in ARMS}
    joints: dict[str, list] = {a: [] for a in ARMS}
    profiles: dict[str, Any] = {}
    episode, holdout, dataset = [], [], []
    have_depth = True
    intrinsics: dict[str, dict[str, float]] = {}
    robot_types, sources = [], []
    size = None
    next_ep = 0
    for repo_id, root in datasets:
        src = open_source(repo_id, root)
        profile = profile_for_robot_type(src.robot_type, override=robot_profile)
        kin = BimanualKinematics(profile)
        profiles[profile.name] = profile
        eps = list(src.episode_indices)[:max_episodes]
        n_train = len(eps) - holdout_episodes
        if n_train < min_train_episodes:
            raise NotEnoughDataError(
                f"{repo_id} has {len(eps)} episode(s); training the synthesis model needs at least "
                f"{min_train_episodes + holdout_episodes} ({min_train_episodes} to train on, "
                f"{holdout_episodes} held out "
                "for validation). Record more demos or lower --holdout-episodes."
            )
        have_depth &= src.layout.has_depth
        robot_types.append(src.robot_type or "")
        sources.append({"repo_id": repo_id, "root": str(root) if root else None, "episodes": len(eps)})
        decoded = [src.read_episode(i) for i in eps]
        calib = [ContactInputs.from_episode(ep, fps=float(src.fps)) for ep in decoded[:3]] if decoded else []
        h0 = decoded[0].left_rgb.shape[1] if decoded else 0
        mount = (
            gripper_masks_for(profile, h0, calib, src.layout.has_depth, gripper_masks, contact_aware=contact_aware)
            if decoded
            else None
        )
        if held_object_masks and not src.layout.has_depth:
            raise ValueError(
                f"--held-object-masks finds held objects in wrist depth, but {repo_id} has none; "
                "train without it (--held-object-masks false)."
            )
        detector = None
        if contact_aware and mount is not None:
            detector = get_method(contact_method)
            detector.fit(calib)
        for j, ep in enumerate(decoded):
            st = np.asarray(ep.state, np.float64)
            if not np.isfinite(st).all():
                logger.warning("%s episode %d has NaN/inf states; skipped for training", repo_id, ep.episode_index)
                continue
            poses = kin.camera_poses(st)
            images = {"left": ep.left_rgb, "right": ep.right_rgb}
            h, w = images["left"].shape[1:3]
            # either arm touching the object makes a frame contact-rich, as augment decides
            rich = None
            if detector is not None:
                rich = detector.detect(ContactInputs.from_episode(ep, fps=float(src.fps))).combined
            if size is None:
                size = (h, w)
            elif size != (h, w):
                raise ValueError(
                    f"{repo_id} has {h}x{w} wrist images, earlier datasets {size[0]}x{size[1]}: train one size"
                )
            for a in ARMS:
                rgb[a].append(images[a])
                cam[a].append(poses[a].astype(np.float64))
                if have_depth:
                    d = ep.left_depth if a == "left" else ep.right_depth
                    depth[a].append(np.asarray(d, np.float32).reshape(len(ep), h, w))
                arm_p = profile.arm(a)
                joints[a].append(st[:, arm_p.state_indices])
                opening = None if arm_p.gripper_state_index is None else st[:, arm_p.gripper_state_index]
                if mount is not None:
                    d = (ep.left_depth if a == "left" else ep.right_depth) if src.layout.has_depth else None
                    if hasattr(mount, "with_mount"):  # contact-aware (hybrid)
                        grip, fixed = mount.with_mount(a, opening, len(ep), d, rich)
                    else:
                        grip = fixed = mount.for_frames(a, opening, len(ep), depth=d)
                    if held_object_masks and rich is not None and rich.any():
                        k = Intrinsics.from_any(arm_p.wrist_camera.intrinsics, w, h).scaled_to(w, h).matrix
                        grip = grip | held_masks(
                            np.asarray(d, np.float32).reshape(len(ep), h, w),
                            images[a],
                            rich,
                            fixed,
                            camera_poses=poses[a],
                            intrinsics=k,
                        )
                    masks[a].append(grip)
                else:
                    masks[a].append(np.zeros((len(ep), h, w), bool))
                intrinsics[a] = dict(arm_p.wrist_camera.intrinsics)
            episode.append(np.full(len(ep), next_ep))
            holdout.append(np.full(len(ep), j >= n_train))
            dataset.append(np.full(len(ep), len(sources) - 1))
            next_ep += 1
    if not episode:
        raise NotEnoughDataError("no usable episodes in the given datasets")
    return WristFrames(
        rgb={a: np.concatenate(rgb[a]) for a in ARMS},
        depth={a: np.concatenate(depth[a]) for a in ARMS} if have_depth else None,
        camera={a: np.concatenate(cam[a]) for a in ARMS},
        masks={a: np.concatenate(masks[a]) for a in ARMS},
        episode=np.concatenate(episode),
        holdout=np.concatenate(holdout),
        dataset=np.concatenate(dataset),
        intrinsics=intrinsics,
        robot_types=robot_types,
        sources=sources,
        joints={a: np.concatenate(joints[a]) for a in ARMS},
        profile=next(iter(profiles.values())) if len(profiles) == 1 else None,
    )


def balanced_weights(dataset: np.ndarray) -> np.ndarray:
    """Draw probabilities for frames of datasets ``dataset`` (one id per frame) under which every dataset is
    drawn equally often, whatever its length: uniform draws favour tasks with long episodes."""
    counts = np.bincount(dataset)
    w = 1.0 / counts[dataset]
    return w / w.sum()


def sample_pairs(
    frames: WristFrames, delta_min: int, delta_max: int, pairs_per_frame: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Source / target frame indices: per frame, ``pairs_per_frame`` offsets ``±U{δ_min..δ_max}`` in its episode."""
    if not 1 <= delta_min <= delta_max:
        raise ValueError(f"need 1 <= delta_min <= delta_max, got {delta_min}, {delta_max}")
    src, tgt = [], []
    ep = frames.episode
    starts = np.r_[0, np.flatnonzero(np.diff(ep)) + 1]
    ends = np.r_[starts[1:], len(ep)]
    for s, e in zip(starts, ends, strict=True):
        for t in range(s, e):
            for _ in range(pairs_per_frame):
                d = int(rng.integers(delta_min, delta_max + 1)) * (1 if rng.random() < 0.5 else -1)
                u = t + d
                if not s <= u < e:
                    u = t - d
                if s <= u < e:
                    src.append(t)
                    tgt.append(u)
    return np.asarray(src, np.int64), np.asarray(tgt, np.int64)


def relative_poses(frames: WristFrames, src: np.ndarray, tgt: np.ndarray) -> np.ndarray:
    """``(P, A, 4, 4)`` camera-frame pose changes ``C(src)^-1 C(tgt)`` (target camera = ``C(src) Δp``)."""
    out = [np.linalg.inv(frames.camera[a][src]) @ frames.camera[a][tgt] for a in ARMS]
    return np.stack(out, axis=1)


def warp_pairs(
    frames: WristFrames,
    src: np.ndarray,
    delta: np.ndarray,
    tgt: np.ndarray | None = None,
    scene: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Each source warped to its target pose: ``uint8 (P, A, H, W, 3)`` images, ``bool (P, A, H, W)`` valid.

    ``scene`` (a :class:`~lerobot_dcoda.synthesis.scene_motion.KinematicSceneMotion`, with ``tgt``): the other
    arm is moved to where its joints are at the target frame, as augment moves it to its relabelled joints, so
    the denoiser trains on the conditioning it samples with.
    """
    from ..synthesis.base import Intrinsics
    from ..synthesis.warp import WarpConfig, warp_view

    assert frames.depth is not None
    h, w = frames.image_size
    cfg = WarpConfig(target_depth=False)
    images = np.empty((len(src), len(ARMS), h, w, 3), np.uint8)
    valid = np.empty((len(src), len(ARMS), h, w), bool)
    labels = motions = None
    if scene is not None:
        assert tgt is not None and frames.joints is not None
        labels, motions = scene(
            {a: frames.depth[a][src] for a in ARMS},
            frames.intrinsics,
            {a: frames.camera[a][src] for a in ARMS},
            {a: frames.joints[a][src] for a in ARMS},
            {a: frames.joints[a][tgt] for a in ARMS},
            {a: frames.masks[a][src] for a in ARMS},
        )
    for j, a in enumerate(ARMS):
        k = Intrinsics.from_any(frames.intrinsics[a], w, h).scaled_to(w, h)
        for i, s in enumerate(src):
            out = warp_view(
                frames.rgb[a][s],
                frames.depth[a][s],
                delta[i, j],
                k,
                frames.masks[a][s],
                cfg,
                None if labels is None else labels[a][i],
                None if motions is None else motions[a][i],
            )
            images[i, j], valid[i, j] = out.image, out.valid
    return images, valid


def mask_to_latent(valid: np.ndarray | torch.Tensor, factor: int) -> torch.Tensor:
    """``bool (..., H, W)`` -> ``float (..., 1, H/f, W/f)``: the share of valid pixels of each latent cell."""
    v = torch.as_tensor(np.asarray(valid), dtype=torch.float32)
    lead = v.shape[:-2]
    v = v.reshape(-1, 1, *v.shape[-2:])
    v = torch.nn.functional.avg_pool2d(v, factor)
    return v.reshape(*lead, 1, *v.shape[-2:])


@dataclass
class PairSet:
    """Encoded training pairs, ready for the denoiser (latents scaled, float16 to halve the memory)."""

    latents: torch.Tensor  # (N_frames, A, C, h, w) scaled latents of every frame
    src: torch.Tensor  # (P,) frame index
    tgt: torch.Tensor  # (P,)
    warp: torch.Tensor | None  # (P, A, C, h, w) latents of the warped sources, None without depth
    valid: torch.Tensor | None  # (P, A, 1, h, w)
    pose: torch.Tensor  # (P, A, 4, 4) float32
    holdout: torch.Tensor  # (P,) bool
    residual_scale: float

    def save(self, path: Path) -> None:
        torch.save(self.__dict__, path)

    @classmethod
    def load(cls, path: Path) -> PairSet:
        return cls(**torch.load(path, weights_only=False))


def build_pairs(
    frames: WristFrames,
    autoencoder,
    *,
    delta_min: int = 5,
    delta_max: int = 15,
    pairs_per_frame: int = 2,
    seed: int = 0,
    progress: bool = True,
    scene: Any = None,
) -> PairSet:
    """Sample pairs, warp (with depth) and encode everything once: the denoiser then trains on latents only.

    ``scene`` (a :class:`~lerobot_dcoda.synthesis.scene_motion.KinematicSceneMotion`): warp with the other arm
    moved by its own joints' change, matching augment's ``--scene-motion``.
    """
    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    src, tgt = sample_pairs(frames, delta_min, delta_max, pairs_per_frame, rng)
    if not len(src):
        raise NotEnoughDataError(f"no frame pairs {delta_min}-{delta_max} steps apart: episodes are too short")
    pose = relative_poses(frames, src, tgt)
    lat = torch.stack([autoencoder.encode_images(torch.from_numpy(frames.rgb[a])) for a in ARMS], dim=1).half()
    warp = valid = None
    if frames.depth is not None:
        chunk = 256
        wl, vl = [], []
        for i in tqdm(range(0, len(src), chunk), desc="warping + encoding pairs", disable=not progress):
            img, val = warp_pairs(frames, src[i : i + chunk], pose[i : i + chunk], tgt[i : i + chunk], scene)
            z = autoencoder.encode_images(torch.from_numpy(img.reshape(-1, *img.shape[2:])))
            wl.append(z.reshape(img.shape[0], len(ARMS), *z.shape[1:]).half())
            vl.append(mask_to_latent(val, autoencoder.downsample_factor).half())
        warp, valid = torch.cat(wl), torch.cat(vl)
    src_t, tgt_t = torch.from_numpy(src), torch.from_numpy(tgt)
    base = warp if warp is not None else lat[src_t]
    train = ~torch.from_numpy(frames.holdout[src])
    resid = (lat[tgt_t][train].float() - base[train].float()).std().item()
    return PairSet(
        latents=lat,
        src=src_t,
        tgt=tgt_t,
        warp=warp,
        valid=valid,
        pose=torch.from_numpy(pose).float(),
        holdout=~train,
        residual_scale=float(max(resid, 1e-3)),
    )
