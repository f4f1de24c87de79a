"""Scripted-expert success rate per task over seeded episodes (physics only: success needs no pixels).

    python benchmarks/experts.py [--episodes 50] [--tasks a,b]

Writes benchmarks/results/experts.json (``success_rate``: task -> rate in [0, 1]).
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import table, write_result


def run_task(name: str, episodes: int, seed0: int) -> dict:
    import gym_dcoda

    env = gym_dcoda.make_env(name, render_images=False)
    outcomes, lengths, failed_seeds = [], [], []
    t0 = time.perf_counter()
    for seed in range(seed0, seed0 + episodes):
        env.reset(seed=seed)
        expert = env.task.make_expert(env)
        success, step = False, 0
        for step in range(env.task.max_episode_steps):  # noqa: B007 (used after the loop)
            _, _, terminated, _, info = env.step(expert.act())
            if terminated:
                success = bool(info["is_success"])
                break
        outcomes.append(success)
        lengths.append(step + 1)
        if not success:
            failed_seeds.append(seed)
    env.close()
    return {
        "success_rate": sum(outcomes) / episodes,
        "median_steps": statistics.median(lengths),
        "max_episode_steps": env.task.max_episode_steps,
        "failed_seeds": failed_seeds,
        "seconds": time.perf_counter() - t0,
    }


def main() -> None:
    import gym_dcoda

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tasks", default=",".join(sorted(gym_dcoda.TASKS)))
    args = p.parse_args()
    results = {t: run_task(t, args.episodes, args.seed) for t in args.tasks.split(",")}
    rows = [
        [
            t,
            f"{r['success_rate']:.0%}",
            r["median_steps"],
            r["max_episode_steps"],
            f"{r['seconds']:.0f}",
            r["failed_seeds"],
        ]
        for t, r in results.items()
    ]
    print(table(rows, ["task", "success", "median steps", "limit", "seconds", "failed seeds"]))
    write_result(
        "experts",
        {
            "success_rate": {t: r["success_rate"] for t, r in results.items()},
            "target_success_rate": 0.9,
            "episodes_per_task": args.episodes,
            "seeds": [args.seed, args.seed + args.episodes - 1],
            "details": results,
        },
    )


if __name__ == "__main__":
    main()
