"""Training the synthesis model: ``lerobot-dcoda train-model`` (issue 4 item 5).

Two stages, each resumable from its last checkpoint (``<output>/checkpoints/<stage>/``: weights, EMA,
optimiser, step, RNG states), with a tqdm progress bar, a JSON-lines log and periodic PNG sample grids:

1. the wrist autoencoder, on random crops of every training frame (the network is fully convolutional, and a
   crop costs a quarter of a full image on a CPU); its ``scaling_factor`` is then set from the latents' std;
2. the denoiser(s) on pre-encoded pairs (:mod:`lerobot_dcoda.models.data`): v-prediction of the residual of
   the target latent over the warped (or plain) source latent, EMA weights for sampling.

``accelerate`` places the models (CPU, one GPU, or several GPUs with ``accelerate launch``) and averages the
gradients; the same script runs everywhere.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..configs import TrainModelConfig
from ..synthesis.base import ARMS
from ..synthesis.metrics import psnr as _psnr
from .autoencoder import WristAutoencoder
from .data import NotEnoughDataError, PairSet, balanced_weights, build_pairs, load_frames
from .denoiser import DCodaDenoiser, pose_features
from .pipeline import ModelInfo, SynthesisModel, resolve_model_path, training_scheduler

logger = logging.getLogger(__name__)


def _save_grid(rows: list[np.ndarray], path: Path) -> None:
    import cv2

    grid = np.concatenate([np.concatenate(list(r), axis=1) for r in rows], axis=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))


class _Checkpointer:
    """Save / restore one stage's training state so that an interrupted run continues where it stopped."""

    def __init__(self, root: Path, stage: str) -> None:
        self.dir = root / "checkpoints" / stage

    def exists(self) -> bool:
        return (self.dir / "state.pt").is_file()

    def save(self, step: int, modules: dict[str, torch.nn.Module], opt, ema: dict[str, Any], extra: dict) -> None:
        tmp = self.dir.with_name(self.dir.name + ".tmp")
        tmp.mkdir(parents=True, exist_ok=True)
        state = {
            "step": step,
            "modules": {k: m.state_dict() for k, m in modules.items()},
            "opt": opt.state_dict(),
            "ema": {k: e.state_dict() for k, e in ema.items()},
            "torch_rng": torch.get_rng_state(),
            "extra": extra,
        }
        torch.save(state, tmp / "state.pt")
        if self.dir.exists():
            import shutil

            shutil.rmtree(self.dir)
        tmp.rename(self.dir)

    def load(self) -> dict:
        return torch.load(self.dir / "state.pt", weights_only=False)


def _log(path: Path, record: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(record) + "\n")


class _LossMeter:
    """Mean training loss over every ``log_every`` steps, to the progress bar and (main process) the log."""

    def __init__(self, bar, log: Path, stage: str, log_every: int, main: bool) -> None:
        self.bar, self.log, self.stage, self.every, self.main = bar, log, stage, log_every, main
        self.losses: list[float] = []

    def add(self, step: int, loss: float) -> None:
        self.losses.append(loss)
        if step % self.every == 0:
            mean = float(np.mean(self.losses))
            self.bar.set_postfix(loss=f"{mean:.4f}")
            if self.main:
                _log(self.log, {"stage": self.stage, "step": step, "train_loss": mean})
            self.losses = []


def _now() -> float:
    return time.perf_counter()


class _TrainingClock:
    """Seconds of training summed over --resume restarts: logged and checkpointed alike, so a resumed run
    continues the count it checkpointed (``done``) instead of restarting at 0."""

    def __init__(self, done: float = 0.0) -> None:
        self._start = _now() - done

    def seconds(self) -> float:
        return _now() - self._start


def _autocast(cfg: TrainModelConfig, dev: torch.device) -> torch.autocast:
    """The training forward passes under --mixed-precision bf16 (no gradient scaler needed, unlike fp16).

    torch's autocast rather than accelerate's mixed_precision: accelerate's state is one per process and
    refuses a second setting, so two train_model calls in one process (a script, the tests) could not differ.
    """
    return torch.autocast(dev.type, dtype=torch.bfloat16, enabled=cfg.mixed_precision == "bf16")


def train_autoencoder(
    cfg: TrainModelConfig, frames, out: Path, init: WristAutoencoder | None, accelerator
) -> WristAutoencoder:
    from diffusers.training_utils import EMAModel
    from tqdm import tqdm

    h, w = frames.image_size
    ae = init or WristAutoencoder(
        image_size=h, latent_channels=cfg.latent_channels, block_out_channels=tuple(cfg.autoencoder_channels)
    )
    train_idx = np.flatnonzero(~frames.holdout)
    weights = balanced_weights(frames.dataset[train_idx]) if cfg.balance_datasets else None
    val_idx = np.flatnonzero(frames.holdout)[:: max(1, int(frames.holdout.sum()) // 64)][:64]
    decoder_only = cfg.autoencoder_train == "decoder"
    if decoder_only:  # train_model checked that there is an init to refine
        if cfg.decoder_extra_blocks > 0:
            ae = ae.grown_decoder(cfg.decoder_extra_blocks).train()
        for p in ae.encoder.parameters():
            p.requires_grad_(False)
    trained = [p for p in ae.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(trained, lr=cfg.autoencoder_lr, weight_decay=0.0)
    ema = EMAModel(ae.parameters(), decay=cfg.ema_decay)
    ck = _Checkpointer(out, "autoencoder")
    step, done_sec = 0, 0.0
    if cfg.resume and ck.exists():
        st = ck.load()
        done_sec = st["extra"].get("sec", 0.0)
        ae.load_state_dict(st["modules"]["autoencoder"])
        opt.load_state_dict(st["opt"])
        ema.load_state_dict(st["ema"]["autoencoder"])
        torch.set_rng_state(st["torch_rng"])
        step = st["step"]
        logger.info("autoencoder: resumed at step %d", step)
    ae, opt = accelerator.prepare(ae, opt)
    dev = accelerator.device
    ema.to(dev)
    main = accelerator.is_main_process
    rng = np.random.default_rng(cfg.seed + step + 1_000_003 * accelerator.process_index)  # ranks draw apart
    total = cfg.autoencoder_steps
    start = step  # the schedule's position survives a resume (``step`` itself moves on below)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.5 * (1 + math.cos(math.pi * min(1.0, (s + start) / max(total, 1))))
    )
    crop = min(cfg.autoencoder_crop, h, w)
    log = out / "train_log.jsonl"
    bar = tqdm(total=total, initial=step, desc="autoencoder", disable=not cfg.progress)
    clock = _TrainingClock(done_sec)
    meter = _LossMeter(bar, log, "autoencoder", cfg.log_every, main)
    if init is not None and step == 0 and main:  # a fine-tune's starting point, for the before / after figure
        model = accelerator.unwrap_model(ae)
        val = _ae_validation(model, ema, frames, val_idx, out / "samples" / "autoencoder_000000.png")
        _log(log, {"stage": "autoencoder", "step": 0, "val_psnr": val, "sec": 0.0})
    while step < total:
        idx = rng.choice(train_idx, cfg.autoencoder_batch_size, p=weights)
        arms = rng.integers(0, len(ARMS), len(idx))
        ys, xs = rng.integers(0, h - crop + 1, len(idx)), rng.integers(0, w - crop + 1, len(idx))
        batch = np.stack(
            [frames.rgb[ARMS[a]][i, y : y + crop, x : x + crop] for i, a, y, x in zip(idx, arms, ys, xs, strict=True)]
        )
        if rng.random() < 0.5:
            batch = batch[:, :, ::-1]  # horizontal flips: cheap extra variety for a small dataset
        x = torch.from_numpy(np.ascontiguousarray(batch)).to(dev).permute(0, 3, 1, 2).float() / 127.5 - 1.0
        with _autocast(cfg, dev):
            rec, mean, logvar = ae(x)
        rec, mean, logvar = rec.float(), mean.float(), logvar.float()  # the loss in float32
        err = rec - x
        loss = err.abs().mean() + err.pow(2).mean()
        if not decoder_only:  # a frozen encoder's posterior is fixed: no KL term to train
            loss = loss + cfg.kl_weight * 0.5 * (mean.pow(2) + logvar.exp() - 1.0 - logvar).mean()
        opt.zero_grad(set_to_none=True)
        accelerator.backward(loss)
        opt.step()
        sched.step()
        ema.step(accelerator.unwrap_model(ae).parameters())
        step += 1
        bar.update(1)
        meter.add(step, loss.item())
        if (step % cfg.save_every == 0 or step == total) and main:
            model = accelerator.unwrap_model(ae)
            val = _ae_validation(model, ema, frames, val_idx, out / "samples" / f"autoencoder_{step:06d}.png")
            sec = clock.seconds()
            _log(log, {"stage": "autoencoder", "step": step, "loss": loss.item(), "val_psnr": val, "sec": sec})
            ck.save(step, {"autoencoder": model}, opt, {"autoencoder": ema}, {"sec": sec})
    accelerator.wait_for_everyone()
    bar.close()
    model = accelerator.unwrap_model(ae)
    ema.copy_to(model.parameters())
    model.eval()
    if init is not None:  # fine-tuning: the denoiser was trained on latents at the init's scale; keep it
        return model
    # unit-scale latents for the diffusion model (LDM's scaling factor)
    sample = np.flatnonzero(~frames.holdout)[:: max(1, len(train_idx) // 256)]
    model.register_to_config(scaling_factor=1.0)
    z = torch.cat([model.encode_images(torch.from_numpy(frames.rgb[a][sample])) for a in ARMS])
    model.register_to_config(scaling_factor=float(1.0 / z.std().clamp_min(1e-6)))
    return model


def _ae_validation(model: WristAutoencoder, ema, frames, val_idx: np.ndarray, png: Path) -> float:
    """Held-out reconstruction PSNR (EMA weights) and a grid of originals over reconstructions."""
    if not len(val_idx):
        return float("nan")
    ema.store(model.parameters())
    ema.copy_to(model.parameters())
    model.eval()
    scale = model.config.scaling_factor
    imgs = torch.from_numpy(np.concatenate([frames.rgb[a][val_idx] for a in ARMS]))
    rec = model.decode_images(model.encode_images(imgs))
    model.register_to_config(scaling_factor=scale)
    model.train()
    ema.restore(model.parameters())
    _save_grid([imgs[:8].numpy(), rec[:8].numpy()], png)
    return float(np.median([_psnr(a, b) for a, b in zip(imgs, rec, strict=True)]))


def _batch(pairs: PairSet, idx: torch.Tensor, depth_dropout: float, gen: torch.Generator):
    """Denoiser inputs for pairs ``idx``: target residual x0, conditioning, pose changes."""
    src = pairs.latents[pairs.src[idx]].float()
    tgt = pairs.latents[pairs.tgt[idx]].float()
    if pairs.warp is not None:
        base = pairs.warp[idx].float()
        valid = pairs.valid[idx].float()  # type: ignore[index]
        drop = torch.rand(len(idx), generator=gen) < depth_dropout  # teaches the RGB-only conditioning too
        base[drop] = src[drop]
        valid[drop] = 0.0
    else:
        base, valid = src, torch.zeros_like(src[:, :, :1])
    return src, base, valid, tgt, pairs.pose[idx]


def train_denoisers(
    cfg: TrainModelConfig, pairs: PairSet, ae: WristAutoencoder, out: Path, init: SynthesisModel | None, accelerator
) -> dict[str, DCodaDenoiser]:
    from diffusers.training_utils import EMAModel
    from tqdm import tqdm

    c, hl = pairs.latents.shape[2], pairs.latents.shape[3]
    keys = ["joint"] if cfg.variant == "dcoda" else list(ARMS)

    def new(num_arms: int) -> DCodaDenoiser:
        return DCodaDenoiser(
            num_arms=num_arms,
            latent_channels=c,
            latent_size=hl,
            block_out_channels=tuple(cfg.denoiser_channels),
            attention_levels=tuple(i == len(cfg.denoiser_channels) - 1 for i in range(len(cfg.denoiser_channels))),
        )

    if init is not None and init.info.variant == cfg.variant:
        dens = {k: init.denoisers[k].train() for k in keys}
    else:
        dens = {k: new(2 if k == "joint" else 1) for k in keys}
    params = [p for d in dens.values() for p in d.parameters()]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=0.0)
    emas = {k: EMAModel(d.parameters(), decay=cfg.ema_decay) for k, d in dens.items()}
    ck = _Checkpointer(out, f"denoiser_{cfg.variant}")
    step, done_sec = 0, 0.0
    if cfg.resume and ck.exists():
        st = ck.load()
        for k, d in dens.items():
            d.load_state_dict(st["modules"][k])
            emas[k].load_state_dict(st["ema"][k])
        opt.load_state_dict(st["opt"])
        torch.set_rng_state(st["torch_rng"])
        step = st["step"]
        done_sec = st["extra"].get("sec", 0.0)
        logger.info("denoiser: resumed at step %d", step)
    prepared = accelerator.prepare(*dens.values(), opt)
    dens = dict(zip(keys, prepared[:-1], strict=True))
    opt = prepared[-1]
    dev = accelerator.device
    for e in emas.values():
        e.to(dev)
    noise_sched = training_scheduler()
    total = cfg.denoiser_steps
    warm = min(200, total // 10 + 1)
    start = step  # the schedule's position survives a resume (``step`` itself moves on below)
    lr_sched = torch.optim.lr_scheduler.LambdaLR(
        opt,
        lambda s: (
            min(1.0, (s + start + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(1.0, (s + start) / max(total, 1))))
        ),
    )
    main = accelerator.is_main_process
    gen = torch.Generator().manual_seed(cfg.seed * 7919 + step + 1_000_003 * accelerator.process_index)
    train_idx = torch.nonzero(~pairs.holdout).flatten()
    val_idx = torch.nonzero(pairs.holdout).flatten()
    if not len(train_idx):
        raise NotEnoughDataError("no training pairs left after holding out episodes")
    val_idx = val_idx[:: max(1, len(val_idx) // 32)][:32]
    tscale = next(iter(dens.values())).config.translation_scale
    log = out / "train_log.jsonl"

    # A fixed held-out batch (fixed noise, timesteps spread over the schedule): its loss is a smooth measure of
    # learning, unlike the training loss, whose random timesteps make it jump from step to step.
    fixed = val_idx if len(val_idx) else train_idx[:32]
    fg = torch.Generator().manual_seed(12345)
    f_src, f_base, f_valid, f_tgt, f_delta = _batch(pairs, fixed, 0.0, fg)
    f_x0 = (f_tgt - f_base) / pairs.residual_scale
    f_noise = torch.randn(f_x0.shape, generator=fg)
    f_t = torch.linspace(0, noise_sched.config.num_train_timesteps - 1, len(fixed)).long()
    f_tt = f_t.repeat_interleave(f_x0.shape[1])
    f_xt = noise_sched.add_noise(f_x0.flatten(0, 1), f_noise.flatten(0, 1), f_tt).reshape(f_x0.shape)
    f_v = noise_sched.get_velocity(f_x0.flatten(0, 1), f_noise.flatten(0, 1), f_tt).reshape(f_x0.shape)
    f_cond = torch.cat([f_src, f_base, f_valid], dim=2)
    f_pose = pose_features(f_delta, tscale)

    @torch.no_grad()
    def fixed_loss() -> float:
        plain = {k: accelerator.unwrap_model(d) for k, d in dens.items()}
        dev_ = accelerator.device
        args = (f_xt.to(dev_), f_t.to(dev_), f_cond.to(dev_), f_pose.to(dev_))
        if "joint" in plain:
            pred = plain["joint"](*args)
        else:
            pred = torch.cat(
                [plain[a](*(x[:, i : i + 1] if x.dim() > 1 else x for x in args)) for i, a in enumerate(keys)], 1
            )
        return float((pred.cpu() - f_v).pow(2).mean())

    if step == 0 and main:
        _log(log, {"stage": f"denoiser_{cfg.variant}", "step": 0, "fixed_loss": fixed_loss()})
    bar = tqdm(total=total, initial=step, desc=f"denoiser ({cfg.variant})", disable=not cfg.progress)
    clock = _TrainingClock(done_sec)
    meter = _LossMeter(bar, log, f"denoiser_{cfg.variant}", cfg.log_every, main)
    while step < total:
        idx = train_idx[torch.randint(len(train_idx), (cfg.batch_size,), generator=gen)]
        src, base, valid, tgt, delta = _batch(pairs, idx, cfg.depth_dropout, gen)
        x0 = (tgt - base) / pairs.residual_scale
        noise = torch.randn(x0.shape, generator=gen)
        t = torch.randint(0, noise_sched.config.num_train_timesteps, (len(idx),), generator=gen)
        xt = noise_sched.add_noise(x0.flatten(0, 1), noise.flatten(0, 1), t.repeat_interleave(x0.shape[1])).reshape(
            x0.shape
        )
        v = noise_sched.get_velocity(x0.flatten(0, 1), noise.flatten(0, 1), t.repeat_interleave(x0.shape[1])).reshape(
            x0.shape
        )
        cond = torch.cat([src, base, valid], dim=2).to(dev)
        pose = pose_features(delta, tscale).to(dev)
        xt, v, t = xt.to(dev), v.to(dev), t.to(dev)
        with _autocast(cfg, dev):
            if "joint" in dens:
                pred = dens["joint"](xt, t, cond, pose)
            else:
                pred = torch.cat(
                    [dens[a](xt[:, i : i + 1], t, cond[:, i : i + 1], pose[:, i : i + 1]) for i, a in enumerate(keys)],
                    1,
                )
        loss = (pred.float() - v).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        accelerator.backward(loss)
        accelerator.clip_grad_norm_(params, 1.0)
        opt.step()
        lr_sched.step()
        for k, d in dens.items():
            emas[k].step(accelerator.unwrap_model(d).parameters())
        step += 1
        bar.update(1)
        meter.add(step, loss.item())
        if (step % cfg.save_every == 0 or step == total) and main:
            plain = {k: accelerator.unwrap_model(d) for k, d in dens.items()}
            val = _denoiser_validation(
                cfg, plain, emas, ae, pairs, val_idx, out / "samples" / f"denoiser_{cfg.variant}_{step:06d}.png"
            )
            sec = clock.seconds()
            _log(
                log,
                {
                    "stage": f"denoiser_{cfg.variant}",
                    "step": step,
                    "loss": loss.item(),
                    "fixed_loss": fixed_loss(),
                    **val,
                    "sec": sec,
                },
            )
            ck.save(step, plain, opt, emas, {"sec": sec})
    accelerator.wait_for_everyone()
    bar.close()
    plain = {k: accelerator.unwrap_model(d) for k, d in dens.items()}
    for k, d in plain.items():
        emas[k].copy_to(d.parameters())
        d.eval()
    return plain


def _denoiser_validation(cfg, dens, emas, ae, pairs: PairSet, val_idx: torch.Tensor, png: Path) -> dict[str, float]:
    """Held-out PSNR of sampled targets (EMA weights) vs the true target frame's reconstruction, and vs the warp."""
    if not len(val_idx):
        return {}
    for k, d in dens.items():
        emas[k].store(d.parameters())
        emas[k].copy_to(d.parameters())
        d.eval()
    info = ModelInfo(
        variant=cfg.variant, residual_scale=pairs.residual_scale, num_inference_steps=cfg.num_inference_steps
    )
    model = SynthesisModel(info, ae, dens)
    src, base, valid, tgt, delta = _batch(pairs, val_idx, 0.0, torch.Generator().manual_seed(0))
    z = model.generate(src, base, valid, delta, generator=torch.Generator().manual_seed(0))
    flat = lambda t: ae.decode_images(t.flatten(0, 1))  # noqa: E731
    out, ref, warp, srcimg = flat(z), flat(tgt), flat(base), flat(src)
    for k, d in dens.items():
        d.train()
        emas[k].restore(d.parameters())
    _save_grid([srcimg[:8].numpy(), warp[:8].numpy(), out[:8].numpy(), ref[:8].numpy()], png)
    return {
        "val_psnr": float(np.median([_psnr(a, b) for a, b in zip(out, ref, strict=True)])),
        "val_psnr_base": float(np.median([_psnr(a, b) for a, b in zip(warp, ref, strict=True)])),
    }


def _same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k].cpu(), b[k].cpu()) for k in a)


def _autoencoder_dir(spec: str) -> Path:
    """The autoencoder folder of a model directory, of an autoencoder-only run (``--denoiser-steps 0``), or bundled."""
    path = Path(spec).expanduser()
    for cand in (path / "autoencoder", path):
        if (cand / "config.json").is_file():
            return cand
    return resolve_model_path(spec) / "autoencoder"


def _past_refinements(training: dict) -> list[dict]:
    past = training.get("autoencoder_refinements")
    if past is None:  # models from before the history was kept hold the latest refinement alone
        past = [training["autoencoder_refinement"]] if "autoencoder_refinement" in training else []
    return list(past)


def _refinement_history(init_training: dict, cfg: TrainModelConfig) -> list[dict]:
    """Every decoder refinement behind a model's autoencoder, oldest first: a refinement of a refinement keeps
    the earlier records (the bundled decoder's provenance), and a model given another model's refined
    autoencoder (``--autoencoder DIR``) inherits that model's history instead of recording its own run."""
    inherited = _kept_refinements(cfg, None) if cfg.autoencoder else []
    if inherited:
        return inherited
    return [*_past_refinements(init_training), {"config": asdict(cfg)}]


def _kept_refinements(cfg: TrainModelConfig, init: SynthesisModel | None) -> list[dict]:
    """The refinement history of an autoencoder this run uses as it is (``--autoencoder DIR``, or ``--init`` with
    ``--autoencoder-steps 0``): new denoisers trained on a refined autoencoder carry its provenance."""
    if cfg.autoencoder:
        index = _autoencoder_dir(cfg.autoencoder).parent / "model_index.json"
        return _past_refinements(json.loads(index.read_text()).get("training", {})) if index.is_file() else []
    if init is not None and cfg.autoencoder_steps <= 0:
        return _past_refinements(init.info.training)
    return []


def _pair_scene_motion(cfg: TrainModelConfig, frames):
    """The training pairs' labeller of the other arm (``--scene-motion``, resolved for this run), or None."""
    from ..synthesis.scene_motion import check_scene_motion_mode, resolve_scene_motion

    check_scene_motion_mode(cfg.scene_motion)
    if cfg.scene_motion == "auto" and cfg.variant == "dmd":  # per arm: augment never gives it the other arm's motion
        return None
    return resolve_scene_motion(cfg.scene_motion, frames.profile, frames.depth is not None)


def _pairs_cache(cfg: TrainModelConfig, ae: WristAutoencoder, out: Path, scene_motion: bool = False) -> Path:
    """Where the encoded pairs are cached: keyed by the data, the pair recipe and the autoencoder's weights, so
    that runs sharing ``--cache-dir`` (e.g. ``dcoda`` and ``dmd`` on one autoencoder) warp and encode once."""
    import hashlib

    h = hashlib.sha256(
        json.dumps(
            [
                cfg.datasets(),
                cfg.delta_min,
                cfg.delta_max,
                cfg.pairs_per_frame,
                cfg.seed,
                cfg.holdout_episodes,
                cfg.gripper_masks,
                *([scene_motion] if scene_motion else []),  # static-warp caches keep their keys
                *(["held"] if cfg.held_object_masks else []),
            ]
        ).encode()
    )
    for v in ae.state_dict().values():
        h.update(v.detach().cpu().float().numpy().tobytes())
    return Path(cfg.cache_dir or out / "cache") / f"pairs_{h.hexdigest()[:16]}.pt"


def train_model(cfg: TrainModelConfig) -> Path:
    """The whole recipe; returns the model directory (``cfg.output_dir``)."""
    from accelerate import Accelerator

    if cfg.variant not in ("dcoda", "dmd"):
        raise ValueError(f"--variant must be dcoda or dmd, got {cfg.variant!r}")
    if cfg.autoencoder_train not in ("all", "decoder"):
        raise ValueError(f"--autoencoder-train must be all or decoder, got {cfg.autoencoder_train!r}")
    if cfg.decoder_extra_blocks and cfg.autoencoder_train != "decoder":
        raise ValueError("--decoder-extra-blocks grows the decoder of a refinement: add --autoencoder-train decoder")
    if cfg.autoencoder_train == "decoder" and (cfg.autoencoder or not cfg.init):
        raise ValueError(
            "--autoencoder-train decoder refines the decoder of the --init model's autoencoder (the encoder stays "
            "frozen); give --init bundled (or a model directory) and no --autoencoder"
        )
    if cfg.mixed_precision not in ("no", "bf16"):
        raise ValueError(f"--mixed-precision must be no or bf16, got {cfg.mixed_precision!r}")
    out = Path(cfg.output_dir)
    if (out / "model_index.json").exists() and not (cfg.resume or cfg.overwrite):
        raise FileExistsError(f"{out} already holds a model; pass --resume to continue training it or --overwrite")
    if out.exists() and cfg.overwrite and not cfg.resume:
        import shutil

        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    torch.manual_seed(cfg.seed)
    accelerator = Accelerator(cpu=cfg.device == "cpu")
    datasets = cfg.datasets()
    if not datasets:
        raise ValueError("give the training data: --repo-id ID [--root DIR] (or --repo-ids / --roots for several)")
    frames = load_frames(
        datasets,
        holdout_episodes=cfg.holdout_episodes,
        robot_profile=cfg.robot_profile,
        gripper_masks=cfg.gripper_masks,
        held_object_masks=cfg.held_object_masks,
    )
    init, init_encoder = None, {}
    if cfg.init:
        init = SynthesisModel.from_pretrained(resolve_model_path(cfg.init))
        init.check_compatible(frames.image_size, list(ARMS), None, strict_robot=False)
        init_encoder = {k: v.clone() for k, v in init.autoencoder.encoder.state_dict().items()}
    # 1. autoencoder
    ae_dir = out / "autoencoder"
    if cfg.autoencoder:
        ae = WristAutoencoder.from_pretrained(_autoencoder_dir(cfg.autoencoder)).float()
    elif (ae_dir / "config.json").exists() and cfg.resume:  # the autoencoder stage had finished
        ae = WristAutoencoder.from_pretrained(ae_dir).float()
    elif init is not None and cfg.autoencoder_steps <= 0:
        ae = init.autoencoder
        if accelerator.is_main_process:
            ae.save_pretrained(ae_dir, safe_serialization=True)
    else:
        ae = train_autoencoder(cfg, frames, out, None if init is None else init.autoencoder.train(), accelerator)
        if accelerator.is_main_process:
            ae.save_pretrained(ae_dir, safe_serialization=True)
    ae = ae.to(accelerator.device).eval()
    for p in ae.parameters():
        p.requires_grad_(False)
    if cfg.denoiser_steps <= 0:
        if init is not None and _same_weights(ae.encoder.state_dict(), init_encoder):
            # the latent space is the encoder's: unchanged, the init's denoisers still fit it, so this run's
            # output is a whole model (e.g. the init with a refined decoder), not just an autoencoder
            history = _refinement_history(init.info.training, cfg)
            training = {**init.info.training, "autoencoder_refinement": history[-1], "autoencoder_refinements": history}
            info = ModelInfo(**{**init.info.__dict__, "training": training})
            if accelerator.is_main_process:
                SynthesisModel(info, ae.cpu(), init.denoisers, init.scheduler).save_pretrained(out)
            accelerator.wait_for_everyone()
        return out
    # 2. pairs (cached: a resumed run does not warp again)
    scene = _pair_scene_motion(cfg, frames)
    cache = _pairs_cache(cfg, ae, out, scene is not None)
    if not accelerator.is_main_process:  # the main process builds the cache, the others load it
        accelerator.wait_for_everyone()
    if cache.exists():
        pairs = PairSet.load(cache)
    else:
        pairs = build_pairs(
            frames,
            ae,
            delta_min=cfg.delta_min,
            delta_max=cfg.delta_max,
            pairs_per_frame=cfg.pairs_per_frame,
            seed=cfg.seed,
            progress=cfg.progress,
            scene=scene,
        )
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        pairs.save(tmp)
        tmp.rename(cache)  # atomic: a concurrent run never loads half a file
    if accelerator.is_main_process:
        accelerator.wait_for_everyone()
    if init is not None and init.info.variant == cfg.variant:
        pairs.residual_scale = init.info.residual_scale  # the scale the init denoiser was trained at
    # 3. denoiser(s)
    dens = train_denoisers(cfg, pairs, ae, out, init, accelerator)
    info = ModelInfo(
        variant=cfg.variant,
        image_size=list(frames.image_size),
        robot_types=sorted({r for r in frames.robot_types if r}),
        residual_scale=pairs.residual_scale,
        num_inference_steps=cfg.num_inference_steps,
        uses_depth=frames.depth is not None,
        training={
            "config": asdict(cfg),
            "sources": frames.sources,
            "frames": len(frames),
            "pairs": len(pairs.src),
            "pair_scene_motion": scene is not None,
            "init": cfg.init,
        },
    )
    kept = _kept_refinements(cfg, init)
    if kept:
        info.training.update(autoencoder_refinement=kept[-1], autoencoder_refinements=kept)
    model = SynthesisModel(info, ae, dens)
    if accelerator.is_main_process:
        model.save_pretrained(out)
    accelerator.wait_for_everyone()
    return out
