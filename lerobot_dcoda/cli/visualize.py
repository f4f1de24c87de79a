"""``lerobot-dcoda visualize --repo-id DST [--root DIR] [--output-dir outputs/visualize]``."""

from __future__ import annotations

from ..configs import VisualizeConfig
from .args import parse


def main(argv: list[str]) -> None:
    from ..visualize import visualize

    cfg = parse(VisualizeConfig, argv, prog="lerobot-dcoda visualize")
    if not cfg.repo_id:
        raise ValueError("--repo-id is required (an augmented dataset written by `lerobot-dcoda augment`)")
    for path in visualize(cfg.repo_id, cfg.root, cfg.output_dir, cfg.max_episodes):
        print(f"wrote {path}")
