"""``identity``: the target view is the source view, unchanged (issue 4 item 4).

Why: it isolates what relabelling alone buys (the policy sees perturbed states with the original images),
and it is the floor every real synthesizer must beat; FACTS.md §7 measured it at ~24.8 dB median PSNR
against the true perturbed view at 1-2 cm (because the gripper, ~30 % of a wrist image, never moves in it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import SynthesisBatch, SynthesisResult, Synthesizer, SynthesizerConfig, register_synthesizer


@dataclass
class IdentityConfig(SynthesizerConfig):
    """No parameters."""


@register_synthesizer("identity", IdentityConfig)
class IdentitySynthesizer(Synthesizer):
    """Returns copies of the source images (bit-exact)."""

    uses_gripper_masks = False

    def _synthesize(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult:
        images = {arm: img.copy() for arm, img in batch.images.items()}
        valid = {arm: np.ones(img.shape[:3], bool) for arm, img in batch.images.items()}
        return SynthesisResult(images=images, valid=valid)
