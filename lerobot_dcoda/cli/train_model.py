"""``lerobot-dcoda train-model --repo-id ID [--root DIR] --output-dir DIR [--init bundled] [--variant dcoda|dmd]``."""

from __future__ import annotations

from ..configs import TrainModelConfig
from .args import parse


def main(argv: list[str]) -> None:
    from ..models.training import train_model

    cfg = parse(TrainModelConfig, argv, prog="lerobot-dcoda train-model")
    out = train_model(cfg)
    print(
        f"synthesis model written to {out}\n"
        f"use it with: lerobot-dcoda augment --synthesizer {cfg.variant} --model {out}"
    )
