"""``lerobot-dcoda eval --policy-path CKPT --task coordinated_lift_ball``: ``lerobot-eval`` with the plugin loaded.

Thin on purpose: LeRobot's own evaluation loop runs; this adds the flags that are easy to get
wrong (``--env.type=dcoda``, ``--env.discover_packages_path``, seeds disjoint from recording)
and prints ``pc_success``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

from ..configs import EvalConfig
from .args import normalize_args, parse


def build_command(cfg: EvalConfig, passthrough: list[str]) -> list[str]:
    if not cfg.policy_path:
        raise ValueError(
            "--policy-path is required (a LeRobot checkpoint, e.g. outputs/train/checkpoints/last/pretrained_model)"
        )
    if not (Path(cfg.policy_path) / "config.json").exists():
        raise FileNotFoundError(f"No LeRobot policy at {cfg.policy_path} (config.json missing).")
    import gym_dcoda

    gym_dcoda.get_task(cfg.task)  # unknown task -> error listing the tasks
    return [
        sys.executable, "-m", "lerobot.scripts.lerobot_eval",
        f"--policy.path={cfg.policy_path}", f"--policy.device={cfg.device}",
        "--env.type=dcoda", f"--env.task={cfg.task}", "--env.discover_packages_path=lerobot_dcoda.env_plugin",
        f"--env.wrist_size={cfg.wrist_size}", f"--env.front_size={cfg.front_size}",
        *([f"--env.wrist_render_size={cfg.wrist_render_size}"] if cfg.wrist_render_size else []),
        f"--eval.n_episodes={cfg.n_episodes}", f"--eval.batch_size={cfg.batch_size}",
        f"--seed={cfg.seed}", f"--output_dir={cfg.output_dir}",
        *passthrough,
    ]  # fmt: skip


def main(argv: list[str]) -> None:
    own = {f.name for f in dataclasses.fields(EvalConfig)} | {"config_path", "help", "h"}
    mine, passthrough = [], []
    for arg in normalize_args(EvalConfig, argv):
        name = arg.lstrip("-").split("=", 1)[0]
        (mine if name in own or not arg.startswith("--") else passthrough).append(arg)
    cfg = parse(EvalConfig, mine, prog="lerobot-dcoda eval")
    cmd = build_command(cfg, passthrough)
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    proc = subprocess.run(cmd, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-eval failed (exit {proc.returncode}); command: {' '.join(cmd)}")
    info = json.loads((Path(cfg.output_dir) / "eval_info.json").read_text())
    overall = info.get("overall", info)
    print(
        f"{cfg.task}: pc_success {overall['pc_success']:.1f}% over {overall['n_episodes']} episodes -> {cfg.output_dir}"
    )
