"""``lerobot-dcoda train-model --repo-id ID [--root DIR] --output-dir DIR [--init bundled] [--variant dcoda|dmd]``."""

from __future__ import annotations

from ..configs import TrainModelConfig
from .args import parse


def main(argv: list[str]) -> None:
    from ..models.training import train_model

    cfg = parse(TrainModelConfig, argv, prog="lerobot-dcoda train-model")
    out = train_model(cfg)
    if not (out / "model_index.json").is_file():  # --denoiser-steps 0 with a new latent space
        print(
            f"autoencoder written to {out / 'autoencoder'}\n"
            f"train denoisers on it with: lerobot-dcoda train-model ... --autoencoder {out}"
        )
        return
    from ..models.pipeline import ModelInfo

    print(
        f"synthesis model written to {out}\n"
        f"use it with: lerobot-dcoda augment --synthesizer {ModelInfo.read(out).variant} --model {out}"
    )
