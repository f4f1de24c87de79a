"""Optional SAM2 gripper masks (the paper's choice, §III-B), only with a user-supplied local checkpoint.

Nothing is downloaded: the backend needs the ``sam2`` package (``pip install sam2``, or the
facebookresearch/sam2 repository) AND a checkpoint file already on disk (e.g.
``sam2.1_hiera_small.pt`` with its config ``configs/sam2.1/sam2.1_hiera_s.yaml``). SAM2 is prompted
with the bounding box of the image-statistics gripper mask (:mod:`.masks`) on each frame and its
mask replaces the static one; the contact decision is then the depth method's (or SSIM's without
depth).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .base import ARMS, ContactInputs, ContactMethod, ContactResult, MissingDependencyError, register_method
from .depth import DepthContacts
from .masks import GripperMasks, estimate_masks
from .ssim import masked_ssim

INSTALL_HINT = (
    "The 'sam2' contact method needs the SAM2 package and a local checkpoint: `pip install sam2` (or install "
    "github.com/facebookresearch/sam2), download a checkpoint such as sam2.1_hiera_small.pt yourself, and pass "
    "checkpoint=/path/to/sam2.1_hiera_small.pt and config=configs/sam2.1/sam2.1_hiera_s.yaml. Nothing is "
    "downloaded automatically. Without SAM2 use 'depth', 'depth_boundary', 'ssim', 'proprio' or 'hybrid'."
)


def require_sam2(checkpoint: str | Path | None) -> Path:
    """The checkpoint path, or a :class:`MissingDependencyError` saying what to install or pass."""
    if importlib.util.find_spec("sam2") is None:
        raise MissingDependencyError("SAM2 is not installed. " + INSTALL_HINT)
    if checkpoint is None:
        raise MissingDependencyError("No SAM2 checkpoint given. " + INSTALL_HINT)
    path = Path(checkpoint).expanduser()
    if not path.is_file():
        raise MissingDependencyError(f"SAM2 checkpoint {path} does not exist. " + INSTALL_HINT)
    return path


@register_method("sam2")
@dataclass
class Sam2Contacts(ContactMethod):
    """Per-frame SAM2 gripper masks feeding the paper's depth (or SSIM) test."""

    checkpoint: str | None = None
    config: str = "configs/sam2.1/sam2.1_hiera_s.yaml"
    device: str = "cpu"
    ssim_threshold: float = 0.995
    depth_params: dict = field(default_factory=dict)
    static_masks: GripperMasks | None = None

    needs = frozenset({"state", "rgb"})

    def __post_init__(self) -> None:
        self._ckpt = require_sam2(self.checkpoint)
        self._predictor = None

    def _load(self):  # pragma: no cover - needs SAM2 and its weights
        if self._predictor is None:
            from sam2.build_sam import build_sam2
            from sam2.sam2_image_predictor import SAM2ImagePredictor

            self._predictor = SAM2ImagePredictor(build_sam2(self.config, str(self._ckpt), device=self.device))
        return self._predictor

    def fit(self, episodes: Sequence[ContactInputs]) -> Sam2Contacts:
        if self.static_masks is None:
            self.static_masks = estimate_masks(episodes)
        return self

    def segment(self, episode: ContactInputs, arm: str) -> np.ndarray:  # pragma: no cover - needs SAM2
        """``bool (T, H, W)`` SAM2 gripper masks, prompted by the static mask's bounding box."""
        assert self.static_masks is not None and episode.rgb is not None
        pred = self._load()
        static = self.static_masks.for_frames(arm, episode.gripper(arm), len(episode))
        out = np.zeros(static.shape, bool)
        for t, img in enumerate(episode.rgb[arm]):
            ys, xs = np.nonzero(static[t])
            if len(xs) == 0:
                continue
            pred.set_image(img)
            box = np.array([xs.min(), ys.min(), xs.max(), ys.max()])
            masks, _scores, _ = pred.predict(box=box, multimask_output=False)
            out[t] = masks[0] > 0
        return out

    def detect(self, episode: ContactInputs) -> ContactResult:  # pragma: no cover - needs SAM2
        self.check(episode)
        if self.static_masks is None:
            self.fit([episode])
        n = len(episode)
        per = {arm: self.segment(episode, arm) for arm in ARMS}
        flags, score = np.zeros((n, 2), bool), np.zeros((n, 2))
        for a, arm in enumerate(ARMS):
            for t in range(n):
                if episode.depth is None:  # the paper's SSIM test against frame 0, on frame 0's SAM2 mask
                    assert episode.rgb is not None
                    score[t, a] = 1.0 - masked_ssim(episode.rgb[arm][0], episode.rgb[arm][t], per[arm][0])
                    flags[t, a] = score[t, a] > 1.0 - self.ssim_threshold
                    continue
                masks = GripperMasks.constant({x: per[x][t] for x in ARMS})
                one = ContactInputs(
                    episode.state[t : t + 1],
                    episode.action[t : t + 1],
                    episode.arms,
                    None,
                    {x: episode.depth[x][t : t + 1] for x in ARMS},
                )
                res = DepthContacts(masks=masks, **self.depth_params).detect(one)
                flags[t, a] = res.per_arm[0, a]
                score[t, a] = 0.0 if res.score is None else res.score[0, a]
        return ContactResult(flags, self.name, score)
