"""LeRobot's own CLIs on our data and simulator: `lerobot-train` on a recorded dataset, `lerobot-eval` in gym_dcoda.

Real processes, real (tiny) ACT training steps, real MuJoCo rollouts; offline.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from lerobot_dcoda.configs import RecordConfig
from lerobot_dcoda.dataset.record import record

BIN = Path(sys.executable).parent


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def test_lerobot_train_then_lerobot_eval_in_the_simulator(tmp_path):
    root = tmp_path / "ds"
    record(
        RecordConfig(
            num_episodes=1,
            repo_id="local/it",
            root=str(root),
            depth=False,
            sim_ground_truth=False,
            wrist_size=64,
            front_size=64,
        )
    )
    train_dir = tmp_path / "train"
    _run(
        [
            str(BIN / "lerobot-train"),
            "--dataset.repo_id=local/it",
            f"--dataset.root={root}",
            "--policy.type=act",
            "--policy.pretrained_backbone_weights=null",
            "--policy.push_to_hub=false",
            "--policy.device=cpu",
            "--policy.dim_model=32",
            "--policy.dim_feedforward=64",
            "--policy.n_heads=2",
            "--policy.chunk_size=5",
            "--policy.n_action_steps=5",
            "--batch_size=2",
            "--steps=2",
            "--save_freq=2",
            "--num_workers=0",
            "--wandb.enable=false",
            f"--output_dir={train_dir}",
        ],
        tmp_path,
    )
    policy = train_dir / "checkpoints" / "last" / "pretrained_model"
    assert (policy / "model.safetensors").exists()
    eval_dir = tmp_path / "eval"
    _run(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={policy}",
            "--env.type=dcoda",
            "--env.task=coordinated_lift_ball",
            "--env.discover_packages_path=lerobot_dcoda.env_plugin",
            "--env.wrist_size=64",
            "--env.front_size=64",
            "--env.episode_length=30",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={eval_dir}",
        ],
        tmp_path,
    )
    info = json.loads((eval_dir / "eval_info.json").read_text())
    overall = info.get("overall", info.get("aggregated", info))
    assert overall["n_episodes"] == 1
    # A 2-step policy cannot lift the ball in 30 steps: the success flag must say so.
    assert overall["pc_success"] == 0.0

    # The same through `lerobot-dcoda eval`, which adds the plugin flags itself.
    out = _run(
        [
            str(BIN / "lerobot-dcoda"), "eval", "--policy-path", str(policy), "--n-episodes", "1",
            "--wrist-size", "64", "--front-size", "64", "--env.episode_length=10", "--output-dir", str(tmp_path / "e2"),
        ],
        tmp_path,
    )  # fmt: skip
    assert "coordinated_lift_ball: pc_success 0.0% over 1 episodes" in out.stdout


def test_eval_without_a_policy_is_a_clear_error(tmp_path, capsys):
    from lerobot_dcoda.cli.main import main

    assert main(["eval", "--policy-path", str(tmp_path / "nope")]) == 1
    assert "No LeRobot policy" in capsys.readouterr().err
