"""Control steps per second: one 10 Hz physics-control step + both 128x128 wrist RGB-D views + the front view.

    python benchmarks/render_speed.py [--task coordinated_lift_ball] [--steps 200] [--repeats 5]

Also measures the components side by side in the same run (physics only; RGB only) so the
ratios are comparable on this shared, noisy machine. Writes benchmarks/results/render_speed.json.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _common import table, write_result


def _rate(env, steps: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    expert = env.task.make_expert(env)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(expert.act())
        if terminated:
            env.reset(seed=int(rng.integers(1 << 30)))
            expert = env.task.make_expert(env)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    import gym_dcoda

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--task", default="coordinated_lift_ball")
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--size", type=int, default=128)
    args = p.parse_args()
    configs = {
        "physics+expert only": dict(render_images=False),
        "RGB (2 wrist + front)": dict(render_images=True, depth=False),
        "RGB-D wrist + RGB front": dict(render_images=True, depth=True),
    }
    envs = {
        k: gym_dcoda.make_env(args.task, wrist_size=args.size, front_size=args.size, **v) for k, v in configs.items()
    }
    rates: dict[str, list[float]] = {k: [] for k in configs}
    rng = np.random.default_rng(0)
    for env in envs.values():
        _rate(env, 10, rng)  # warm-up: GL context, first compile of shaders
    for _ in range(args.repeats):  # interleaved, so a noisy neighbour hits every config alike
        for k, env in envs.items():
            rates[k].append(_rate(env, args.steps, rng))
    med = {k: statistics.median(v) for k, v in rates.items()}
    full = med["RGB-D wrist + RGB front"]
    rows = [[k, f"{med[k]:.1f}", f"{min(v):.1f}", f"{max(v):.1f}", f"{med[k] / full:.2f}"] for k, v in rates.items()]
    print(table(rows, ["configuration", "median steps/s", "min", "max", "ratio to full"]))
    print(f"\nfull configuration: {full:.1f} steps/s (target >= 20)")
    write_result(
        "render_speed",
        {
            "steps_per_s": full,
            "target_steps_per_s": 20.0,
            "task": args.task,
            "image_size": args.size,
            "steps_per_repeat": args.steps,
            "repeats": args.repeats,
            "median_steps_per_s": med,
            "all_runs": rates,
            "physics_substeps": envs["physics+expert only"].n_substeps,
            "n_mesh_faces": int(envs["physics+expert only"].model.nmeshface),
        },
    )


if __name__ == "__main__":
    main()
