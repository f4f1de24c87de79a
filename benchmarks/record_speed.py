"""Wall time of `lerobot-dcoda record` (expert rollouts + rendering + video encoding + writing).

    python benchmarks/record_speed.py [--episodes 50] [--task coordinated_lift_ball]

Writes benchmarks/results/record_speed.json (``seconds``, ``episodes``, ``frames_per_s``).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from _common import table, write_result


def main() -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.record import record

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--task", default="coordinated_lift_ball")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        cfg = RecordConfig(task=args.task, num_episodes=args.episodes, repo_id="local/bench", root=str(root))
        t0 = time.perf_counter()
        record(cfg)
        seconds = time.perf_counter() - t0
        meta = LeRobotDatasetMetadata("local/bench", root=root)
        frames = meta.total_frames
        size_mb = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) / 1e6
    rows = [[args.task, args.episodes, frames, f"{seconds:.0f}", f"{frames / seconds:.1f}", f"{size_mb:.1f}"]]
    print(table(rows, ["task", "episodes", "frames", "seconds", "frames/s", "MB on disk"]))
    write_result(
        "record_speed",
        {
            "task": args.task,
            "episodes": args.episodes,
            "frames": frames,
            "seconds": seconds,
            "frames_per_s": frames / seconds,
            "dataset_mb": size_mb,
            "target_seconds": 600,
            "config": "defaults: 128 px wrist RGB-D + 128 px front, video, simulator ground truth",
        },
    )


if __name__ == "__main__":
    main()
