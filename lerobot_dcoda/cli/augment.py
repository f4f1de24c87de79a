"""``lerobot-dcoda augment --repo-id SRC [--root DIR] --output-repo-id DST [--output-root DIR] ...``."""

from __future__ import annotations

import time

from ..configs import AugmentConfig
from .args import parse


def main(argv: list[str]) -> None:
    from ..transform import DCodaTransform

    cfg = parse(AugmentConfig, argv, prog="lerobot-dcoda augment")
    t0 = time.perf_counter()
    result, stats = DCodaTransform(cfg).run()
    sec = time.perf_counter() - t0
    sel = stats["augmented"] + stats["infeasible"] + stats["skipped_invalid"]
    per = f" ({cfg.num_twins} twins per source episode)" if cfg.num_twins > 1 else ""
    print(
        f"augmented {cfg.repo_id} -> {result.repo_id} at {result.root}\n"
        f"  episodes: {result.num_original_episodes} original + {result.num_augmented_episodes} augmented{per}; "
        f"replaced states {stats['augmented']}/{sel} selected (k={cfg.k}); infeasible kept original "
        f"{stats['infeasible']}; NaN / out-of-limit frames kept original {stats['skipped_invalid']}; "
        f"contact-rich share {stats['contact_frames'] / max(stats['frames'], 1):.0%}; {sec:.0f} s"
    )
    if cfg.num_shards > 1:
        print(
            f"  shard {cfg.shard_index} of {cfg.num_shards} (twins only); once every shard is done: "
            f"lerobot-dcoda merge-shards --repo-id {cfg.repo_id} --shards DIR0 DIR1 ... --output-root DIR"
        )
