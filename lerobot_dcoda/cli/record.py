"""``lerobot-dcoda record --task coordinated_lift_ball --num-episodes 50 --repo-id local/lift_ball --root DIR``."""

from __future__ import annotations

from ..configs import RecordConfig
from .args import parse


def main(argv: list[str]) -> None:
    from ..dataset.record import record

    cfg = parse(RecordConfig, argv, prog="lerobot-dcoda record")
    root = record(cfg)
    from ..dataset.describe import describe

    print(describe(cfg.repo_id, root))
