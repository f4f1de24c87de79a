"""The paper's RGB-only contact detector: SSIM of the masked gripper region against frame 0.

D-CODA §III-B: "If depth images are unavailable, we infer contact events by checking whether the
grippers are fully visible within the wrist camera view using the Structural Similarity Index
(SSIM)". Per frame and arm: the mean SSIM (Wang et al. 2004; Gaussian window 11 px, sigma 1.5, on
grey levels) over the gripper mask of frame 0, between this frame and frame 0; below ``threshold``
(the reference uses 0.995) the gripper is occluded or its fingers have closed on something, i.e.
contact-rich. The mask comes from the images' colour stability (:func:`estimate_masks` with
``source="rgb"``) unless given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .base import ARMS, ContactInputs, ContactResult, register_method
from .masks import GripperMasks, MaskedContactMethod
from .temporal import debounce

_C1 = (0.01 * 255) ** 2
_C2 = (0.03 * 255) ** 2


def ssim_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM of two grey images (float, 0-255), Gaussian-weighted 11x11 window, sigma 1.5."""
    a, b = a.astype(np.float64), b.astype(np.float64)

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    num = (2 * mu_a * mu_b + _C1) * (2 * cov + _C2)
    den = (mu_a**2 + mu_b**2 + _C1) * (var_a + var_b + _C2)
    return num / den


def masked_ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray, erode_px: int = 0) -> float:
    """Mean SSIM over ``mask`` of two RGB (or grey) uint8 images.

    ``erode_px`` shrinks the mask first so that the SSIM windows of the pixels averaged do not reach
    far into the (moving) background next to the gripper.
    """
    if erode_px > 0:
        eroded = cv2.erode(mask.astype(np.uint8), np.ones((2 * erode_px + 1,) * 2, np.uint8)).astype(bool)
        mask = eroded if eroded.any() else mask
    if a.ndim == 3:
        a = cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2GRAY)
        b = cv2.cvtColor(np.ascontiguousarray(b), cv2.COLOR_RGB2GRAY)
    m = ssim_map(a, b)
    return float(m[mask].mean()) if mask.any() else 1.0


@register_method("ssim")
@dataclass
class SSIMContacts(MaskedContactMethod):
    """Paper's SSIM method for RGB-only data (see the module docstring)."""

    threshold: float = 0.995
    erode_px: int = 5  # the SSIM window half-width: averaged windows stay on the gripper
    min_run: int = 1
    masks: GripperMasks | None = None
    mask_params: dict = field(default_factory=dict)

    needs = frozenset({"state", "rgb"})
    mask_source = "rgb"

    def detect(self, episode: ContactInputs) -> ContactResult:
        self.check(episode)
        if self.masks is None:
            self.fit([episode])
        assert self.masks is not None and episode.rgb is not None
        n = len(episode)
        score = np.zeros((n, 2))
        for a, arm in enumerate(ARMS):
            rgb = episode.rgb[arm]
            mask = self.masks.for_frames(arm, episode.gripper(arm), n)[0]
            ref = cv2.cvtColor(np.ascontiguousarray(rgb[0]), cv2.COLOR_RGB2GRAY)
            for t in range(n):
                cur = cv2.cvtColor(np.ascontiguousarray(rgb[t]), cv2.COLOR_RGB2GRAY)
                score[t, a] = 1.0 - masked_ssim(ref, cur, mask, self.erode_px)  # larger = more contact-like
        flags = score > 1.0 - self.threshold
        flags = np.stack([debounce(flags[:, i], self.min_run) for i in range(2)], axis=1)
        return ContactResult(flags, self.name, score)
