"""Copy trained synthesis models into the package as the bundled checkpoints (float16, <= 50 MB in all).

    .venv/bin/python tools/bundle_model.py outputs/bundled_training

Writes lerobot_dcoda/models/bundled/{dcoda,dmd}/ and TRAINING.md (steps, wall time and validation figures
from each run's train_log.jsonl), so that what ships says how it was made.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from lerobot_dcoda.models.pipeline import BUNDLED_DIR, SynthesisModel  # noqa: E402

LIMIT_MB = 50


def _summary(log: Path) -> dict[str, dict]:
    out: dict[str, dict] = {}
    if not log.is_file():
        return out
    for line in log.read_text().splitlines():
        r = json.loads(line)
        s = out.setdefault(r["stage"], {})
        s["steps"] = max(s.get("steps", 0), r["step"])
        for k in ("val_psnr", "val_psnr_base", "fixed_loss", "sec"):
            if k in r:
                s[k] = r[k]
                if k == "fixed_loss" and "fixed_loss_start" not in s:
                    s["fixed_loss_start"] = r[k]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("training_dir", help="the OUT of tools/train_bundled_model.sh (holds autoencoder/, dcoda/, dmd/)")
    ap.add_argument("--variants", nargs="+", default=["dcoda", "dmd"])
    ap.add_argument(
        "--refinement",
        action="store_true",
        help="training_dir is the OUT of tools/refine_bundled_decoder.sh: bundle its models and add a decoder "
        "refinement section to TRAINING.md (the denoisers' own training record stays as it was)",
    )
    ap.add_argument(
        "--fine-tune",
        action="store_true",
        help="training_dir is a `train-model --init bundled --autoencoder-steps 0` run of the dcoda denoiser: bundle "
        "it as dcoda (the shared autoencoder is checked unchanged) and add a fine-tune paragraph to TRAINING.md",
    )
    args = ap.parse_args()
    root = Path(args.training_dir)
    if args.refinement:
        _bundle_refinement(root, args.variants)
        return
    if args.fine_tune:
        _bundle_fine_tune(root)
        return
    lines = [
        "# How the bundled models were trained",
        "",
        "From `tools/train_bundled_model.sh` (this machine: 2 CPU cores).",
        "",
    ]
    for variant in args.variants:
        src = root / variant
        dst = BUNDLED_DIR / variant
        model = SynthesisModel.from_pretrained(src)
        if dst.exists():
            shutil.rmtree(dst)
        model.save_pretrained(dst, half=True)
        size = sum(f.stat().st_size for f in dst.rglob("*") if f.is_file())
        cfg = model.info.training.get("config", {})
        lines.append(f"## {variant}: {size / 1e6:.1f} MB")
        lines.append("")
        lines.append(
            f"- data: {len(model.info.training.get('sources', []))} datasets, "
            f"{model.info.training.get('frames')} frames, {model.info.training.get('pairs')} training pairs "
            f"(|δ| in [{cfg.get('delta_min')}, {cfg.get('delta_max')}] steps)"
        )
        for run, stage in ((root / "autoencoder", "autoencoder"), (src, f"denoiser_{variant}")):
            s = _summary(run / "train_log.jsonl").get(stage, {})
            if s:
                lines.append(
                    f"- {stage}: {s.get('steps')} steps, {s.get('sec', 0) / 60:.0f} min of training "
                    f"(summed over --resume restarts), "
                    + ", ".join(f"{k} {v:.3f}" for k, v in s.items() if k not in ("steps", "sec"))
                )
        lines.append("")
    lines.append(_total_line())
    (BUNDLED_DIR / "TRAINING.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


REFINEMENT = "## Decoder refinements (encoder frozen)"


def _total_line() -> str:
    """TRAINING.md's last line: what the bundled models weigh now; refuses to bundle past the size limit."""
    total = sum(f.stat().st_size for f in BUNDLED_DIR.rglob("*") if f.is_file())
    if total > LIMIT_MB * 1e6:
        raise SystemExit(f"bundled models take {total / 1e6:.1f} MB > {LIMIT_MB} MB")
    return f"Total: {total / 1e6:.1f} MB (limit {LIMIT_MB} MB)."


def _training_md_body() -> str:
    """TRAINING.md without its Total line (each bundling step rewrites that line)."""
    text = (BUNDLED_DIR / "TRAINING.md").read_text().rstrip("\n")
    body, sep, _ = text.rpartition("\n\nTotal: ")
    return body if sep else text


def _bundle_refinement(root: Path, variants: list[str]) -> None:
    """Swap in the refined decoder; the denoisers are bit-identical to the bundled ones (the run checks their
    latent space is unchanged), so TRAINING.md keeps their record and gains one paragraph per refinement (a
    refinement of the bundled model is refinement n + 1 of its history; earlier paragraphs stay)."""
    models = {v: SynthesisModel.from_pretrained(root / v) for v in variants}
    for variant, model in models.items():
        dst = BUNDLED_DIR / variant
        shutil.rmtree(dst)
        model.save_pretrained(dst, half=True)
    records = [json.loads(line) for line in (root / "dcoda" / "train_log.jsonl").read_text().splitlines()]
    vals = [r for r in records if r["stage"] == "autoencoder" and "val_psnr" in r]
    training = models["dcoda"].info.training
    n = len(training["autoencoder_refinements"])  # this refinement is the n-th of the model's history
    cfg = training["autoencoder_refinement"]["config"]
    head, _, rest = _training_md_body().partition(REFINEMENT)
    section, more, after = rest.partition("\n## ")  # the sections after it (the fine-tunes) stay as they are
    keep = [
        p for p in section.strip().split("\n\n") if p.startswith("Refinement ") and int(p.split()[1].rstrip(":")) < n
    ]
    balance = ", frames drawn evenly across the datasets" if cfg.get("balance_datasets") else ""
    keep.append(
        f"Refinement {n}: from `tools/refine_bundled_decoder.sh`, the shared autoencoder's decoder trained further "
        f"on the same 14 datasets with the encoder frozen (latents bit-identical, so both denoisers are kept "
        f"unchanged): {cfg.get('decoder_extra_blocks', 0)} residual block(s) added per decoder stage (identity at "
        f"the start), {vals[-1]['step']} steps, batch {cfg['autoencoder_batch_size']}, "
        f"{cfg['autoencoder_crop']}px crops{balance}, lr {cfg['autoencoder_lr']:g} (cosine), "
        f"{vals[-1]['sec'] / 60:.0f} min of training. Held-out reconstruction (median PSNR of the validation frames): "
        f"{vals[0]['val_psnr']:.3f} dB before, {vals[-1]['val_psnr']:.3f} dB after."
    )
    text = (
        head.rstrip("\n")
        + f"\n\n{REFINEMENT}\n\n"
        + "\n\n".join(keep)
        + (f"\n\n## {after.rstrip()}" if more else "")
        + f"\n\n{_total_line()}\n"
    )
    (BUNDLED_DIR / "TRAINING.md").write_text(text)
    print(text)


FINE_TUNE = "## Denoiser fine-tunes (dcoda; autoencoder unchanged)"


def _bundle_fine_tune(root: Path) -> None:
    """The dcoda denoiser trained further from the bundled one; the autoencoder must be the one dmd shares.

    The previous bundled model's training record moves under ``training.base`` of the new ``model_index.json``
    (a fine-tune's own record starts at its --init), so the history stays complete.
    """
    import torch

    from lerobot_dcoda.models.pipeline import ModelInfo

    model = SynthesisModel.from_pretrained(root)
    training = model.info.training
    if model.info.variant != "dcoda" or training.get("init") != "bundled":
        raise SystemExit(f"{root} is not a dcoda fine-tune of the bundled model (variant / training.init)")
    shared = SynthesisModel.from_pretrained("bundled:dmd", variant="dmd").autoencoder.state_dict()
    for k, v in model.autoencoder.state_dict().items():
        if not torch.equal(v.half(), shared[k].half()):
            raise SystemExit(
                f"{root}'s autoencoder differs from the bundled one ({k}): train with --autoencoder-steps 0"
            )
    previous = ModelInfo.read(BUNDLED_DIR / "dcoda").training
    training["base"] = previous
    dst = BUNDLED_DIR / "dcoda"
    shutil.rmtree(dst)
    model.save_pretrained(dst, half=True)
    cfg = training["config"]
    n = 1 + _count_fine_tunes(previous)
    s = _summary(root / "train_log.jsonl").get("denoiser_dcoda", {})
    nan = float("nan")
    motion = (
        "pairs warped with the other arm moved to its joints at t+δ (`--scene-motion kinematic`), "
        if training.get("pair_scene_motion")
        else ""
    )
    if cfg.get("held_object_masks") or cfg.get("gripper_masks") == "hybrid":
        motion += (
            f"with augment's masks (`--gripper-masks {cfg.get('gripper_masks')} --held-object-masks "
            f"{str(bool(cfg.get('held_object_masks'))).lower()}`: contacts detected, what the grippers hold kept "
            "fixed), "
        )
    para = (
        f"Fine-tune {n}: `train-model --variant dcoda --init bundled --autoencoder-steps 0` on the same 14 datasets, "
        f"{motion}{training.get('pairs')} pairs, {s.get('steps')} steps, batch {cfg['batch_size']}, lr {cfg['lr']:g} "
        f"(cosine), mixed precision {cfg.get('mixed_precision', 'no')}, {s.get('sec', 0) / 60:.0f} min of training "
        f"at {cfg.get('num_threads') or 'default'} threads; fixed-batch loss {s.get('fixed_loss_start', nan):.3f} "
        f"-> {s.get('fixed_loss', nan):.3f}, held-out val_psnr {s.get('val_psnr', nan):.3f} "
        f"(warp {s.get('val_psnr_base', nan):.3f})."
    )
    body = _training_md_body()
    if FINE_TUNE not in body:
        body += f"\n\n{FINE_TUNE}"
    text = body + f"\n\n{para}\n\n{_total_line()}\n"
    (BUNDLED_DIR / "TRAINING.md").write_text(text)
    print(text)


def _count_fine_tunes(training: dict) -> int:
    return 0 if "base" not in training else 1 + _count_fine_tunes(training["base"])


if __name__ == "__main__":
    main()
