"""`lerobot-dcoda train`: lerobot-train options pass through, the dcoda group augments once and is cached."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

BIN = Path(sys.executable).parent
POLICY = Path(__file__).resolve().parents[1] / "policies" / "act_dcoda_chunk15.yaml"


def _train(args: list[str], home: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(home)}
    proc = subprocess.run([str(BIN / "lerobot-dcoda"), "train", *args], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_train_augments_once_then_reuses_the_cache(lift_ball_dataset, tmp_path):
    tiny = ["--policy.device=cpu", "--policy.dim_model=32", "--policy.dim_feedforward=64", "--policy.n_heads=2",
            "--policy.n_decoder_layers=1", "--steps=1", "--batch_size=2", "--num_workers=0"]  # fmt: skip
    # A training config file with a dcoda section (the paper's ACT config plus our group).
    cfg = yaml.safe_load(POLICY.read_text())
    cfg["dcoda"] = {"synthesizer": "identity", "episodes": [0], "k": 6}
    cfg["dataset"] = {"repo_id": lift_ball_dataset.repo_id, "root": lift_ball_dataset.root}
    path = tmp_path / "train.yaml"
    path.write_text(yaml.safe_dump(cfg))
    home = tmp_path / "home"
    _train([f"--config_path={path}", f"--output_dir={tmp_path / 'run1'}", *tiny], home)
    cache = list((home / "dcoda_cache").iterdir())
    assert len(cache) == 1 and (cache[0] / "meta" / "dcoda.json").exists()
    assert (tmp_path / "run1" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").exists()
    train_cfg = yaml.safe_load(
        (tmp_path / "run1" / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text()
    )
    assert train_cfg["dataset"]["root"] == str(cache[0])
    # The same augmentation asked for on the command line: no recomputation.
    out = _train(
        [f"--config_path={POLICY}", f"--dataset.repo_id={lift_ball_dataset.repo_id}",
         f"--dataset.root={lift_ball_dataset.root}", "--dcoda.synthesizer=identity", "--dcoda.episodes=[0]",
         f"--output_dir={tmp_path / 'run2'}", *tiny],
        home,
    )  # fmt: skip
    assert "reusing the cached augmented dataset" in out.stdout
    assert len(list((home / "dcoda_cache").iterdir())) == 1
