"""End-to-end throughput and memory of `lerobot-dcoda augment` on recorded lift-ball episodes (issue 5, Performance).

For each requested size N (``--episodes 10,50``) a dataset of N scripted-expert lift-ball episodes is
recorded once and cached under ``--cache`` (default ``/tmp/dcoda_bench_augment``; the larger sets extend
the smaller ones with ``record --resume``, so the 10 episodes are the first 10 of the 50). The augment
then runs in a fresh child process exactly as a user runs it (``lerobot-dcoda augment``, default
synthesizer, originals + twins written), so its wall time includes start-up, decoding, FK/IK,
contact detection, synthesis, encoding and LeRobot's aggregation, and ``os.wait4`` gives that child's
own peak RSS (not the benchmark's, which holds the recorder's simulator).

The issue's targets are stated for the learned ``dcoda`` model with the bundled checkpoint: the default
(``--synthesizer dcoda``); ``--synthesizer warp`` measures the training-free reprojection instead.

    .venv/bin/python benchmarks/augment_throughput.py --episodes 10,50     # records ~8 min, augments after

Writes benchmarks/results/augment_throughput.json (``frames_per_s``, ``peak_rss_mb``, ``episodes`` for the
largest size, and ``runs``: one entry per size).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import table, write_result  # noqa: E402

REPO_ID = "local/bench_augment_lift_ball"
TASK = "coordinated_lift_ball"
TARGET_SECONDS_50 = 20 * 60
TARGET_RSS_MB = 4096
MODEL_NOTES = {
    "dcoda": "the learned joint two-arm model, bundled checkpoint (lerobot_dcoda/models/bundled/dcoda), CPU",
    "dmd": "the per-arm baseline, bundled checkpoint, CPU",
    "warp": "the training-free RGB-D reprojection",
}


def _valid(root: Path, episodes: int) -> bool:
    info = root / "meta" / "info.json"
    return info.is_file() and json.loads(info.read_text()).get("total_episodes") == episodes


def ensure_dataset(cache: Path, episodes: int) -> Path:
    """A cached dataset of ``episodes`` lift-ball demos; grown from the largest smaller cached one when present.

    Growing by ``record --resume`` (seeds continue where the smaller set stopped) spends only the extra
    episodes' recording time and keeps the sizes nested, so 10 vs 50 compares like with like.
    """
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.record import record

    root = cache / f"lift_ball_{episodes}"
    if _valid(root, episodes):
        return root
    shutil.rmtree(root, ignore_errors=True)
    smaller = sorted(
        (int(p.name.rsplit("_", 1)[1]) for p in cache.glob("lift_ball_*") if p.name.rsplit("_", 1)[1].isdigit()),
        reverse=True,
    )
    base = next((n for n in smaller if n < episodes and _valid(cache / f"lift_ball_{n}", n)), None)
    tmp = cache / f".lift_ball_{episodes}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    if base is None:
        record(RecordConfig(task=TASK, num_episodes=episodes, repo_id=REPO_ID, root=str(tmp)))
    else:
        shutil.copytree(cache / f"lift_ball_{base}", tmp)
        record(RecordConfig(task=TASK, num_episodes=episodes - base, repo_id=REPO_ID, root=str(tmp), resume=True))
    os.replace(tmp, root)  # only a complete dataset is ever reused
    return root


def augment_in_child(
    src: Path, out: Path, synthesizer: str, log: Path, precision: str = "auto", steps: int | None = None
) -> dict:
    """Run ``lerobot-dcoda augment`` in a child process; its wall seconds and its own peak RSS (MB)."""
    shutil.rmtree(out, ignore_errors=True)
    shutil.rmtree(out.parent / f".{out.name}.dcoda-partial", ignore_errors=True)
    cmd = [sys.executable, "-m", "lerobot_dcoda.cli.main", "augment", "--repo-id", REPO_ID, "--root", str(src)]
    cmd += ["--output-repo-id", f"{REPO_ID}_dcoda", "--output-root", str(out), "--synthesizer", synthesizer]
    cmd += ["--precision", precision] + (["--num-inference-steps", str(steps)] if steps else [])
    t0 = time.perf_counter()
    with log.open("w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    rc = os.waitstatus_to_exitcode(status)
    proc.returncode = rc  # reaped by wait4 above; tell Popen so it does not wait again
    if rc != 0:
        raise RuntimeError(f"augment failed (rc {rc}); see {log}:\n{log.read_text()[-3000:]}")
    lines = [line.strip() for line in log.read_text().splitlines()]
    summary = [line for line in lines if line.startswith(("augmented", "episodes"))]
    return {"seconds": seconds, "peak_rss_mb": usage.ru_maxrss / 1024.0, "summary": summary}  # ru_maxrss is KiB


def _model_steps(synthesizer: str) -> int | None:
    """The bundled model's default DDIM steps (its ``ModelInfo``), None for a training-free synthesizer."""
    from lerobot_dcoda.models.pipeline import VARIANTS, ModelInfo, resolve_model_path

    if synthesizer not in VARIANTS:
        return None
    return ModelInfo.read(resolve_model_path(f"bundled:{synthesizer}")).num_inference_steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", default="10,50", help="comma-separated dataset sizes, e.g. 10,50")
    p.add_argument("--synthesizer", default="dcoda", help="default: dcoda with the bundled model")
    p.add_argument("--cache", default="/tmp/dcoda_bench_augment", help="where recorded datasets are kept for reuse")
    p.add_argument("--precision", default="auto", help="augment --precision (learned synthesizers): auto, float32 ...")
    p.add_argument(
        "--num-inference-steps", type=int, default=None, help="augment --num-inference-steps (default: the model's)"
    )
    p.add_argument("--results", default=None, help="JSON path (default benchmarks/results/augment_throughput.json)")
    args = p.parse_args()
    sizes = sorted({int(x) for x in args.episodes.split(",") if x.strip()})
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    print(f"note: {MODEL_NOTES.get(args.synthesizer, args.synthesizer)}", flush=True)

    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    runs = []
    for n in sizes:
        t0 = time.perf_counter()
        src = ensure_dataset(cache, n)
        record_s = time.perf_counter() - t0
        frames = int(LeRobotDatasetMetadata(REPO_ID, root=src).total_frames)
        print(f"[{n} episodes] dataset {src} ({frames} frames, ready in {record_s:.0f} s); augmenting...", flush=True)
        log = cache / f"augment_{n}.log"
        res = augment_in_child(src, cache / f"out_{n}", args.synthesizer, log, args.precision, args.num_inference_steps)
        run = {
            "episodes": n,
            "source_frames": frames,
            "seconds": res["seconds"],
            "frames_per_s": frames / res["seconds"],
            "peak_rss_mb": res["peak_rss_mb"],
            "seconds_per_episode": res["seconds"] / n,
            "summary": res["summary"],
        }
        runs.append(run)
        print(
            f"[{n} episodes] {res['seconds']:.0f} s, {run['frames_per_s']:.2f} frames/s, "
            f"peak RSS {res['peak_rss_mb']:.0f} MB",
            flush=True,
        )

    rows = [
        [
            r["episodes"],
            r["source_frames"],
            f"{r['seconds']:.0f}",
            f"{r['frames_per_s']:.2f}",
            f"{r['seconds_per_episode']:.1f}",
            f"{r['peak_rss_mb']:.0f}",
        ]
        for r in runs
    ]
    print(table(rows, ["episodes", "source frames", "seconds", "frames/s", "s/episode", "peak RSS MB"]))
    largest = runs[-1]
    est_50 = largest["seconds_per_episode"] * 50
    rss_growth = largest["peak_rss_mb"] / runs[0]["peak_rss_mb"] if len(runs) > 1 else None
    print(
        f"targets: 50 episodes <= {TARGET_SECONDS_50 // 60} min (measured/extrapolated {est_50 / 60:.1f} min), "
        f"peak RSS <= {TARGET_RSS_MB} MB (max {max(r['peak_rss_mb'] for r in runs):.0f} MB)"
        + (f", RSS {sizes[-1]} vs {sizes[0]} episodes x{rss_growth:.2f}" if rss_growth else "")
    )
    print(f"note: {MODEL_NOTES.get(args.synthesizer, args.synthesizer)}")
    write_result(
        "augment_throughput",
        {
            "task": TASK,
            "synthesizer": args.synthesizer,
            "precision": args.precision,
            # DDIM steps per twin: the learned model's own default unless told (what the figure was sampled with)
            "num_inference_steps": args.num_inference_steps or _model_steps(args.synthesizer),
            "model_note": MODEL_NOTES.get(args.synthesizer, args.synthesizer),
            "episodes": largest["episodes"],
            "frames_per_s": largest["frames_per_s"],
            "peak_rss_mb": largest["peak_rss_mb"],
            "seconds": largest["seconds"],
            "runs": runs,
            "rss_growth_ratio": rss_growth,
            "estimated_seconds_50_episodes": est_50,
            "targets": {"seconds_50_episodes": TARGET_SECONDS_50, "peak_rss_mb": TARGET_RSS_MB},
            "config": "augment defaults (k=6, seed 0, hybrid contacts, originals + twins, video); 128 px RGB-D wrists",
            "measured_in": "child process (os.wait4 ru_maxrss); wall time includes interpreter start-up",
        },
        path=args.results,
    )


if __name__ == "__main__":
    main()
