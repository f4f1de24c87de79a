"""``lerobot-dcoda info --repo-id ID [--root DIR]`` or ``lerobot-dcoda info --tasks``."""

from __future__ import annotations

from ..configs import InfoConfig
from .args import parse


def main(argv: list[str]) -> None:
    cfg = parse(InfoConfig, argv, prog="lerobot-dcoda info")
    if cfg.tasks or cfg.repo_id is None:
        import gym_dcoda

        print("Simulator tasks (gym ids under gym_dcoda/, LeRobot: --env.type=dcoda --env.task=<name>):")
        for name, cls in sorted(gym_dcoda.TASKS.items()):
            print(f"  {name:<28} gym_dcoda/{gym_dcoda.gym_name(name):<32} {cls.description}")
        return
    from ..dataset.describe import describe

    print(describe(cfg.repo_id, cfg.root))
