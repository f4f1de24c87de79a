"""Image-quality metrics for the synthesis benchmark, in NumPy / OpenCV (no scikit-image here).

Why three PSNRs (FACTS.md §8): ~72 % of wrist pixels do not change between source and target (the gripper,
flat table), so whole-image PSNR flatters every method; the benchmark also scores the pixels that change
and the scene with the gripper masked out.
"""

from __future__ import annotations

import cv2
import numpy as np

# A pixel "changes" between two views when some channel differs by more than this (0-255 scale).
CHANGE_THRESHOLD = 8


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, peak: float = 255.0) -> float:
    """PSNR (dB) of two ``(H, W[, C])`` images, over the pixels where ``mask`` is True (all by default).

    Returns ``inf`` for identical inputs and ``nan`` for an empty mask.
    """
    d = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2
    if mask is not None:
        m = np.asarray(mask, bool)
        if not m.any():
            return float("nan")
        d = d[m]
    mse = float(d.mean())
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(peak**2 / mse))


def ssim(a: np.ndarray, b: np.ndarray, peak: float = 255.0) -> float:
    """Mean SSIM (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5, K1 = 0.01, K2 = 0.03), channel-averaged."""
    x = np.asarray(a, np.float64)
    y = np.asarray(b, np.float64)
    if x.ndim == 2:
        x, y = x[..., None], y[..., None]
    c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2

    def blur(z: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(z, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    vals = []
    for c in range(x.shape[-1]):
        xc, yc = x[..., c], y[..., c]
        mx, my = blur(xc), blur(yc)
        sxx = blur(xc * xc) - mx * mx
        syy = blur(yc * yc) - my * my
        sxy = blur(xc * yc) - mx * my
        s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        vals.append(s[5:-5, 5:-5].mean())  # drop the border where the window leaves the image
    return float(np.mean(vals))


def changed_pixels(source: np.ndarray, target: np.ndarray, threshold: int = CHANGE_THRESHOLD) -> np.ndarray:
    """``bool (H, W)``: pixels where the true target differs from the source (what a synthesizer must move)."""
    diff = np.abs(np.asarray(source, np.int16) - np.asarray(target, np.int16))
    return diff.max(axis=-1) > threshold
