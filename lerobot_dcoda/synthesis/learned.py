"""``dcoda`` and ``dmd``: the learned synthesizers (issue 4 items 2-4), over :mod:`lerobot_dcoda.models`.

Per batch: (with wrist depth) each arm's source is reprojected to its target pose with the gripper held fixed
(the ``warp`` geometry) and that warp plus its validity mask become conditioning; source and warp are encoded
by the wrist autoencoder; the denoiser samples the target latents of BOTH arms in ``num_inference_steps``
DDIM steps (``dcoda``: one joint network, evaluations shared by the two arms; ``dmd``: one network per arm);
the decoded targets get the arm's own gripper pixels back from the source (the gripper moves with the
camera, so it is exactly where it was: FACTS.md §7), and the target depth is the warp's.

Each sample's noise comes from its own seed drawn from the call's generator, so a sample's output does not
depend on which other samples share its batch (``tests/test_synthesis_learned.py`` permutes a batch).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from .base import SynthesisBatch, SynthesisResult, Synthesizer, SynthesizerConfig, register_synthesizer
from .warp import WarpConfig, WarpSynthesizer


@dataclass
class LearnedConfig(SynthesizerConfig):
    """Settings shared by ``dcoda`` and ``dmd``."""

    # "bundled" (the checkpoint inside the package) or a model directory from `lerobot-dcoda train-model`.
    model: str = "bundled"
    # DDIM steps; default: the model's own (model_index.json). Network evaluations per pair = steps (x2 for dmd).
    num_inference_steps: int | None = None
    # Pairs per network batch.
    batch_size: int = 32
    device: str = "cpu"
    # Paste the arm's own gripper pixels from the source over the decoded target (needs gripper masks).
    keep_gripper: bool = True
    # Use the depth warp as conditioning when the batch has depth (False: RGB-only conditioning).
    use_depth: bool = True
    # With depth: keep the warp's observed (reprojected) pixels and take the model's output only where the warp
    # had no source content (disocclusions, the image border). The model then only fills holes; off, it also
    # corrects observed pixels (the other arm's motion, lighting) at its autoencoder's resolution. On by
    # default because it measured better: +0.9 dB PSNR / +0.08 SSIM mean over the 7 simulated tasks
    # (benchmarks/results/nvs_quality.json, dcoda vs dcoda_full): the bundled autoencoder (~29 dB) blurs
    # observed pixels more than reprojection errs. Without depth there is no warp and the flag does nothing.
    keep_observed: bool = True
    # Refuse a model trained on another robot_type (its images are out of distribution): fine-tune it instead.
    strict_robot: bool = True
    # Torch threads for sampling (0: torch's default).
    num_threads: int = 0
    # Network precision: "auto" (bfloat16 autocast where the hardware computes it natively: AMX / AVX512-BF16
    # CPUs, bf16 GPUs; float32 elsewhere), "float32" or "bfloat16". See models.pipeline.sampling_dtype.
    precision: str = "auto"
    # With depth: move the batch's labelled scene parts (the OTHER arm, by its own relabelled joints:
    # SynthesisBatch.part_labels / part_motions, from synthesis.scene_motion) in the conditioning warp. It
    # needs both arms' perturbations at once, i.e. joint synthesis: on for dcoda, off for dmd.
    scene_motion: bool = True


@dataclass
class DCodaConfig(LearnedConfig):
    """The joint two-arm model."""


@dataclass
class DmdConfig(LearnedConfig):
    """The per-arm baseline (Bimanual DMD): one independent model per arm.

    Independent also in its geometry: an arm's view is made from that arm's perturbation alone, so the other
    arm's motion (``scene_motion``) is not used unless switched on.
    """

    model: str = "bundled"
    scene_motion: bool = False


class _LearnedSynthesizer(Synthesizer):
    variant = "dcoda"
    config: LearnedConfig

    def __init__(self, config: LearnedConfig | None = None) -> None:
        super().__init__(config)
        steps = self.config.num_inference_steps
        if steps is not None and steps < 1:  # before loading the model: a bad flag costs nothing
            raise ValueError(f"num_inference_steps must be a whole number >= 1 (DDIM steps), got {steps!r}")
        from ..models.pipeline import SynthesisModel

        self.model = SynthesisModel.from_pretrained(self.config.model, device=self.config.device, variant=self.variant)
        if self.model.info.variant != self.variant:
            raise ValueError(
                f"{self.config.model} is a {self.model.info.variant!r} model; the {self.name!r} synthesizer needs a "
                f"{self.variant!r} one (train it with `lerobot-dcoda train-model --variant {self.variant}`)"
            )
        self.steps = int(self.config.num_inference_steps or self.model.info.num_inference_steps)
        self.evals_per_pair = self.steps * len(self.model.denoisers)  # type: ignore[misc]
        self._warp = WarpSynthesizer(WarpConfig(require_gripper_mask=False))
        from ..models.pipeline import sampling_dtype

        self.dtype = sampling_dtype(self.config.precision, self.model.device)

    @property
    def uses_scene_motion(self) -> bool:
        return self.config.scene_motion

    @property
    def model_id(self) -> str:
        return self.config.model

    def check_dataset(self, image_size: tuple[int, int], arms: list[str], robot_type: str | None) -> None:
        """Refuse a dataset the model was not trained for (called by ``augment`` before any work)."""
        self.model.check_compatible(image_size, arms, robot_type, strict_robot=self.config.strict_robot)

    def _synthesize(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult:
        from ..models.data import mask_to_latent

        arms = list(self.model.info.arms)
        h, w = batch.images[arms[0]].shape[1:3]
        self.model.check_compatible((h, w), batch.arms, None, strict_robot=False)
        n = batch.batch_size
        seeds = rng.integers(0, 2**31 - 1, size=n)
        masks = self._warp.gripper_masks(batch) if (batch.gripper_masks or batch.sim is not None) else {}
        warped = None
        if batch.depth is not None and self.config.use_depth:
            wb = replace(batch, gripper_masks={a: m for a, m in masks.items() if m is not None} or None)
            if not self.config.scene_motion:
                wb = replace(wb, part_labels=None, part_motions=None)
            warped = self._warp.warp_batch(wb, rng)
        ae = self.model.autoencoder
        factor = ae.downsample_factor
        old_threads = torch.get_num_threads()
        if self.config.num_threads:
            torch.set_num_threads(self.config.num_threads)
        try:
            out = {a: np.empty_like(batch.images[a]) for a in arms}
            with self.model.autocast(self.dtype):  # bfloat16 where native (config.precision)
                for s in range(0, n, self.config.batch_size):
                    sl = slice(s, min(n, s + self.config.batch_size))
                    src = torch.stack([ae.encode_images(torch.from_numpy(batch.images[a][sl])) for a in arms], 1)
                    if warped is not None:
                        base = torch.stack([ae.encode_images(torch.from_numpy(warped.images[a][sl])) for a in arms], 1)
                        valid = torch.stack([mask_to_latent(warped.valid[a][sl], factor) for a in arms], 1)  # type: ignore[index]
                    else:
                        base, valid = src, torch.zeros_like(src[:, :, :1])
                    delta = torch.from_numpy(np.stack([batch.perturbations[a][sl] for a in arms], 1))
                    noise = torch.stack(
                        [torch.randn(src.shape[1:], generator=torch.Generator().manual_seed(int(k))) for k in seeds[sl]]
                    )
                    z = self.model.generate(src, base, valid, delta, noise=noise, steps=self.steps)
                    for i, a in enumerate(arms):
                        out[a][sl] = ae.decode_images(z[:, i]).numpy()
        finally:
            torch.set_num_threads(old_threads)
        if self.config.keep_observed and warped is not None and warped.valid is not None:
            for a in arms:
                v = warped.valid[a]
                out[a][v] = warped.images[a][v]
        if self.config.keep_gripper:
            for a in arms:
                m = masks.get(a)
                if m is not None:
                    out[a][m] = batch.images[a][m]
        return SynthesisResult(
            images=out,
            valid=None if warped is None else warped.valid,
            depth=None if warped is None else warped.depth,
            info={"evals_per_pair": self.evals_per_pair, "model": self.config.model, "dtype": str(self.dtype)},
        )


@register_synthesizer("dcoda", DCodaConfig)
class DCodaSynthesizer(_LearnedSynthesizer):
    """Both arms' target views from ONE network with cross-arm attention (D-CODA)."""

    variant = "dcoda"


@register_synthesizer("dmd", DmdConfig)
class DmdSynthesizer(_LearnedSynthesizer):
    """Each arm's target view from its own network, independently (the paper's Bimanual DMD baseline)."""

    variant = "dmd"
