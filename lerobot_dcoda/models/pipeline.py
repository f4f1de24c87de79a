"""A trained synthesis model on disk and its few-step sampler (issue 4 items 3 and 5).

Layout of a model directory (``save_pretrained`` / ``from_pretrained``, diffusers-style subfolders, every
weight file safetensors, every config JSON)::

    model_index.json          what the model is for: variant, arms, image size, robot types, scales, training
    autoencoder/              WristAutoencoder (config.json + diffusion_pytorch_model.safetensors)
    denoiser/                 DCodaDenoiser, num_arms=2            (variant "dcoda": one joint network)
    denoiser_left/ _right/    DCodaDenoiser, num_arms=1 each       (variant "dmd": one network per arm)
    scheduler/                the diffusers noise schedule (v-prediction)

Sampling uses diffusers' ``DDIMScheduler`` (deterministic, ``eta = 0``) with ``num_inference_steps``
network evaluations per augmented pair (both arms share them in the joint model; ``dmd`` needs one per arm).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from ..synthesis.base import ARMS
from .autoencoder import WristAutoencoder
from .denoiser import DCodaDenoiser, pose_features

FORMAT = "lerobot-dcoda-synthesis-model"
VARIANTS = ("dcoda", "dmd")
BUNDLED_DIR = Path(__file__).resolve().parent / "bundled"


PRECISIONS = ("auto", "float32", "bfloat16")


def sampling_dtype(precision: str, device: str | torch.device = "cpu") -> torch.dtype:
    """The dtype the networks sample in: ``"auto"`` is bfloat16 where the hardware computes it natively.

    Why: on a CPU with AMX / AVX512-BF16 (current Xeons) bfloat16 autocast runs the denoiser ~3x and the
    autoencoder ~2x faster than float32, and the sampled views score the same against ground truth
    (benchmarks/nvs_quality.py, ``dcoda_fp32``). Elsewhere bfloat16 is emulated and slower, so ``auto`` keeps
    float32. The scheduler arithmetic and the uint8 conversion stay in float32 either way.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    if precision != "auto":
        return getattr(torch, precision)
    dev = torch.device(device)
    if dev.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float32
    if dev.type == "cpu":
        native = any(
            getattr(torch.cpu, f, lambda: False)() for f in ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
        )
        return torch.bfloat16 if native else torch.float32
    return torch.float32


class ModelMismatchError(ValueError):
    """A model is asked to synthesize for data it was not trained for (image size, cameras, robot)."""


def training_scheduler(num_train_timesteps: int = 1000) -> DDPMScheduler:
    """The forward process: cosine schedule (zero terminal SNR in practice), v-prediction (FACTS.md §8)."""
    return DDPMScheduler(
        num_train_timesteps=num_train_timesteps,
        beta_schedule="squaredcos_cap_v2",
        prediction_type="v_prediction",
        clip_sample=False,
    )


def resolve_model_path(model: str | Path, variant: str = "dcoda") -> Path:
    """``"bundled"`` (the package's checkpoint of ``variant``), ``"bundled:<variant>"`` or a directory."""
    if str(model) == "bundled":
        return BUNDLED_DIR / variant
    if str(model) in {f"bundled:{v}" for v in VARIANTS}:
        return BUNDLED_DIR / str(model).split(":", 1)[1]
    path = Path(model).expanduser()
    if not (path / "model_index.json").is_file():
        if str(model).startswith("bundled"):
            raise FileNotFoundError(f"no bundled model {model!r}; have 'bundled' (dcoda) and 'bundled:dmd'")
        raise FileNotFoundError(
            f"{path} is not a D-CODA synthesis model (no model_index.json). Train one with "
            "`lerobot-dcoda train-model --repo-id ... --output-dir DIR` or use --model bundled."
        )
    return path


def directory_hash(path: Path) -> str:
    """SHA-256 over the model's weight and config files (provenance in ``meta/dcoda.json``)."""
    h = hashlib.sha256()
    for f in sorted(path.rglob("*")):
        if f.is_file() and f.suffix in {".json", ".safetensors"} and "checkpoint" not in f.parts:
            h.update(f.relative_to(path).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@dataclass
class ModelInfo:
    """``model_index.json``: everything needed to check a model against a dataset before using it."""

    variant: str = "dcoda"
    arms: list[str] = field(default_factory=lambda: list(ARMS))
    image_size: list[int] = field(default_factory=lambda: [128, 128])
    robot_types: list[str] = field(default_factory=list)
    residual_scale: float = 1.0
    num_inference_steps: int = 10
    uses_depth: bool = True
    training: dict[str, Any] = field(default_factory=dict)
    format: str = FORMAT

    @classmethod
    def read(cls, path: Path) -> ModelInfo:
        data = json.loads((path / "model_index.json").read_text())
        if data.get("format") != FORMAT:
            raise ValueError(f"{path}/model_index.json is not a {FORMAT} (format {data.get('format')!r})")
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})

    def write(self, path: Path) -> None:
        path.mkdir(parents=True, exist_ok=True)
        (path / "model_index.json").write_text(json.dumps(self.__dict__, indent=2) + "\n")


class SynthesisModel:
    """Autoencoder + denoiser(s) + schedule; ``generate`` maps conditioning latents to target latents."""

    def __init__(
        self,
        info: ModelInfo,
        autoencoder: WristAutoencoder,
        denoisers: dict[str, DCodaDenoiser],
        scheduler: DDPMScheduler | None = None,
    ) -> None:
        if info.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {info.variant!r}")
        self.info = info
        self.autoencoder = autoencoder
        self.denoisers = denoisers  # "joint" -> 2-arm net, or arm name -> 1-arm net
        self.scheduler = scheduler or training_scheduler()

    # ------------------------------------------------------------------ I/O
    def save_pretrained(self, path: str | Path, half: bool = False) -> Path:
        """Write the model directory; ``half`` stores weights as float16 (the bundled checkpoint's 50 MB limit)."""
        path = Path(path)
        self.info.write(path)
        for name, module in [
            ("autoencoder", self.autoencoder),
            *((self._folder(k), d) for k, d in self.denoisers.items()),
        ]:
            m = module
            if half:
                import copy

                m = copy.deepcopy(module).half()
            m.save_pretrained(path / name, safe_serialization=True)
        self.scheduler.save_pretrained(path / "scheduler")
        return path

    @staticmethod
    def _folder(key: str) -> str:
        return "denoiser" if key == "joint" else f"denoiser_{key}"

    @classmethod
    def from_pretrained(
        cls, model: str | Path, device: str | torch.device = "cpu", variant: str = "dcoda"
    ) -> SynthesisModel:
        path = resolve_model_path(model, variant)
        info = ModelInfo.read(path)
        ae = WristAutoencoder.from_pretrained(path / "autoencoder").float().to(device).eval()
        keys = ["joint"] if info.variant == "dcoda" else list(info.arms)
        dens = {k: DCodaDenoiser.from_pretrained(path / cls._folder(k)).float().to(device).eval() for k in keys}
        sched = DDPMScheduler.from_pretrained(path / "scheduler")
        model_ = cls(info, ae, dens, sched)
        model_.path = path  # type: ignore[attr-defined]
        return model_

    @property
    def device(self) -> torch.device:
        return self.autoencoder.device

    @property
    def evals_per_pair(self) -> int:
        return self.info.num_inference_steps * len(self.denoisers)

    # ------------------------------------------------------------ checking
    def check_compatible(
        self, image_size: tuple[int, int], arms: list[str], robot_type: str | None, *, strict_robot: bool = True
    ) -> None:
        """Raise :class:`ModelMismatchError` naming the mismatch (image size, camera set, robot)."""
        if list(image_size) != list(self.info.image_size):
            raise ModelMismatchError(
                f"the synthesis model was trained on {self.info.image_size[0]}x{self.info.image_size[1]} wrist images, "
                f"the dataset has {image_size[0]}x{image_size[1]}. Train a model on this data: "
                "`lerobot-dcoda train-model --repo-id ... --output-dir DIR` and pass --model DIR."
            )
        if sorted(arms) != sorted(self.info.arms):
            raise ModelMismatchError(
                f"the synthesis model synthesizes the wrist cameras of arms {self.info.arms}, the dataset has {arms}"
            )
        if strict_robot and robot_type and self.info.robot_types and robot_type not in self.info.robot_types:
            raise ModelMismatchError(
                f"the synthesis model was trained on robot(s) {self.info.robot_types}, the dataset's robot_type is "
                f"{robot_type!r}: its images would be out of distribution. Fine-tune it on this dataset "
                "(`lerobot-dcoda train-model --repo-id ... --init bundled --output-dir DIR`, then --model DIR)."
            )

    # ------------------------------------------------------------ sampling
    def autocast(self, dtype: torch.dtype) -> torch.autocast:
        """Mixed precision for the networks (``dtype`` from :func:`sampling_dtype`); float32: a no-op."""
        return torch.autocast(self.device.type, dtype=dtype, enabled=dtype != torch.float32)

    def sampling_scheduler(self, steps: int | None = None) -> DDIMScheduler:
        s = DDIMScheduler.from_config(self.scheduler.config, timestep_spacing="trailing", clip_sample=False)
        s.set_timesteps(steps or self.info.num_inference_steps)
        return s

    def _predict(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        if "joint" in self.denoisers:
            return self.denoisers["joint"](x, t, cond, pose)
        outs = [
            self.denoisers[a](x[:, i : i + 1], t, cond[:, i : i + 1], pose[:, i : i + 1])
            for i, a in enumerate(self.info.arms)
        ]
        return torch.cat(outs, dim=1)

    @torch.no_grad()
    def generate(
        self,
        src: torch.Tensor,
        base: torch.Tensor,
        valid: torch.Tensor,
        delta: torch.Tensor,
        generator: torch.Generator | None = None,
        steps: int | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Target latents ``(B, A, C, h, w)`` from source latents, base (warped or source) latents, their
        validity ``(B, A, 1, h, w)`` and camera-frame pose changes ``delta`` ``(B, A, 4, 4)``; ``noise`` (the
        initial sample, shaped like ``base``) overrides ``generator``."""
        dev = self.device
        src, base, valid = src.to(dev).float(), base.to(dev).float(), valid.to(dev).float()
        cond = torch.cat([src, base, valid], dim=2)
        tscale = self.denoisers[next(iter(self.denoisers))].config.translation_scale
        pose = pose_features(delta.to(dev).float(), tscale)
        sched = self.sampling_scheduler(steps)
        x = (noise if noise is not None else torch.randn(base.shape, generator=generator)).to(dev).float()
        for t in sched.timesteps:
            tt = torch.full((x.shape[0],), int(t), device=dev, dtype=torch.long)
            v = self._predict(x, tt, cond, pose).float()  # the DDIM update in float32 under autocast too
            x = sched.step(v.flatten(0, 1), t, x.flatten(0, 1)).prev_sample.reshape(x.shape)
        return base + x * self.info.residual_scale
