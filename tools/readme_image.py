"""Render the README picture: left wrist, front and right wrist views of one task mid-episode.

python tools/readme_image.py [--task coordinated_lift_ball] [--step 70]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

import gym_dcoda


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="coordinated_lift_ball")
    p.add_argument("--step", type=int, default=70)
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "views.png"))
    args = p.parse_args()
    env = gym_dcoda.make_env(args.task, wrist_size=args.size, front_size=args.size)
    obs, _ = env.reset(seed=0)
    expert = env.task.make_expert(env)
    for _ in range(args.step):
        obs, *_ = env.step(expert.act())
    row = np.concatenate([obs["pixels"][c] for c in ("left_wrist", "front", "right_wrist")], axis=1)
    cv2.imwrite(args.out, row[..., ::-1])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
