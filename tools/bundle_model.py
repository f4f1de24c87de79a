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
    args = ap.parse_args()
    root = Path(args.training_dir)
    lines = [
        "# How the bundled models were trained",
        "",
        "From `tools/train_bundled_model.sh` (this machine: 2 CPU cores).",
        "",
    ]
    total = 0
    for variant in args.variants:
        src = root / variant
        dst = BUNDLED_DIR / variant
        model = SynthesisModel.from_pretrained(src)
        if dst.exists():
            shutil.rmtree(dst)
        model.save_pretrained(dst, half=True)
        size = sum(f.stat().st_size for f in dst.rglob("*") if f.is_file())
        total += size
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
                    f"- {stage}: {s.get('steps')} steps, {s.get('sec', 0) / 60:.0f} min wall (this run; "
                    f"resumed runs count from their restart), "
                    + ", ".join(f"{k} {v:.3f}" for k, v in s.items() if k not in ("steps", "sec"))
                )
        lines.append("")
    total = sum(f.stat().st_size for f in BUNDLED_DIR.rglob("*") if f.is_file())
    if total > LIMIT_MB * 1e6:
        raise SystemExit(f"bundled models take {total / 1e6:.1f} MB > {LIMIT_MB} MB")
    lines.append(f"Total: {total / 1e6:.1f} MB (limit {LIMIT_MB} MB).")
    (BUNDLED_DIR / "TRAINING.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
