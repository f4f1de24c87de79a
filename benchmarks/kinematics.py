"""Benchmark of the geometry core's kinematics (issue 3 item 3): FK accuracy vs MuJoCo, batched IK
success and throughput on targets near poses recorded from expert episodes.

    python benchmarks/kinematics.py [--episodes 10] [--out benchmarks/results/kinematics.json]

IK targets: each recorded end-effector pose moved by a random translation of 0-2 cm and a random
rotation of 0-0.1 rad, seeded with that frame's own joints. Solved: < 1 mm and < 0.01 rad.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import torch_run_info, write_result
from expert_episodes import ARMS, record

from lerobot_dcoda.robots.kinematics import BimanualKinematics, IKConfig
from lerobot_dcoda.robots.poses import axis_angle_to_matrix, make_pose, pose_error, random_unit_vectors

OUT = Path(__file__).resolve().parent / "results" / "kinematics.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="all", help="comma-separated task names, or 'all' registered tasks")
    ap.add_argument("--episodes", type=int, default=5, help="expert episodes per task")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats (median reported)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    info = torch_run_info()
    kin = BimanualKinematics("dcoda_bimanual_ur5e")

    import gym_dcoda

    tasks = list(gym_dcoda.TASKS) if args.tasks == "all" else args.tasks.split(",")
    t0 = time.perf_counter()
    eps, per_task, skipped = [], {}, {}
    for task in tasks:
        try:
            got = record(task, args.episodes)
        except Exception as e:  # a task under development must not hide the others' numbers
            skipped[task] = f"{type(e).__name__}: {e}"
            continue
        per_task[task] = {"episodes": len(got), "frames": int(sum(len(e["state"]) for e in got))}
        for e in got:
            e["task"] = task
        eps += got
    rec_s = time.perf_counter() - t0
    if not eps:
        raise SystemExit(f"no expert episodes recorded: {skipped}")
    task_of_row = np.concatenate([[e["task"]] * len(e["state"]) for e in eps])
    state = np.concatenate([e["state"] for e in eps]).astype(np.float64)
    qpos = np.concatenate([e["qpos"] for e in eps])
    exact = np.zeros_like(state)
    exact[:, 0:6], exact[:, 7:13] = qpos[:, :6], qpos[:, 6:]
    n = len(state)

    # ---------------------------------------------------------------- FK accuracy
    fk_err: dict[str, dict[str, float]] = {}
    truth = {"camera": "camera", "end_effector": "ee", "flange": "flange"}
    for label, s in (("dataset_float32_state", state), ("exact_qpos", exact)):
        poses = kin.poses(s)
        for frame, key in truth.items():
            for i, a in enumerate(ARMS):
                ref = np.concatenate([e[key][:, i] for e in eps])
                pos, rot = pose_error(poses[a][frame], ref)
                d = fk_err.setdefault(f"{label}/{frame}", {"pos_m": 0.0, "rot_rad": 0.0})
                d["pos_m"], d["rot_rad"] = max(d["pos_m"], float(pos.max())), max(d["rot_rad"], float(rot.max()))
    fk_times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        kin.poses(state)
        fk_times.append(time.perf_counter() - t)

    # ---------------------------------------------------------------- IK
    rng = np.random.default_rng(0)
    ee = kin.end_effector_poses(state)
    targets = {}
    for a in ARMS:
        d = random_unit_vectors(rng, n) * rng.uniform(0.0, 0.02, (n, 1))
        r = axis_angle_to_matrix(random_unit_vectors(rng, n) * rng.uniform(0.0, 0.1, (n, 1)))
        targets[a] = make_pose(None, d) @ ee[a] @ make_pose(r, None)
    cfg = IKConfig()
    ik_times, res = [], None
    for _ in range(args.repeats):
        t = time.perf_counter()
        res = kin.ik(targets, state, "end_effector", cfg)
        ik_times.append(time.perf_counter() - t)
    assert res is not None
    pos_err = np.concatenate([res[a].pos_err for a in ARMS])
    rot_err = np.concatenate([res[a].rot_err for a in ARMS])
    solved = (pos_err < 1e-3) & (rot_err < 1e-2)
    task2 = np.concatenate([task_of_row, task_of_row])
    for task in per_task:
        per_task[task]["ik_success_rate"] = float(solved[task2 == task].mean())
    joint_change = np.concatenate(
        [np.abs(res[a].q - state[:, idx]).max(1) for a, idx in (("left", slice(0, 6)), ("right", slice(7, 13)))]
    )
    # throughput of one large batch (both arms' targets, one arm's chain): the sampler's workload
    big = np.concatenate([targets["left"]] * 4)
    seed = np.concatenate([state[:, :6]] * 4)
    big_times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        kin.arms["left"].ik(big, seed, "end_effector", cfg)
        big_times.append(time.perf_counter() - t)

    ik_med = float(np.median(ik_times))
    result = {
        "tasks": per_task,
        "tasks_skipped": skipped,
        "episodes": len(eps),
        "frames": n,
        "ik_targets": int(2 * n),
        "ik_success_rate": float(solved.mean()),
        "ik_solves_per_s": float(2 * n / ik_med),
        "ik_solves_per_s_batch_x4": float(len(big) / float(np.median(big_times))),
        "ik_ms_median_batch": ik_med * 1e3,
        "ik_pos_err_m": {"median": float(np.median(pos_err)), "max": float(pos_err.max())},
        "ik_rot_err_rad": {"median": float(np.median(rot_err)), "max": float(rot_err.max())},
        "ik_max_joint_change_rad": {"median": float(np.median(joint_change)), "max": float(joint_change.max())},
        "ik_iterations_total": int(sum(r.iterations for r in res.values())),
        "fk_max_pos_err_m": fk_err["dataset_float32_state/camera"]["pos_m"],
        "fk_max_rot_err_rad": fk_err["dataset_float32_state/camera"]["rot_rad"],
        "fk_errors": fk_err,
        "fk_ms_median": float(np.median(fk_times)) * 1e3,
        "fk_poses_per_s": float(3 * 2 * n / np.median(fk_times)),
        "ik_config": cfg.__dict__,
        "targets": "recorded end-effector poses moved by U(0, 2 cm) along a uniform direction and rotated by "
        "U(0, 0.1 rad) about a uniform axis; seed = the frame's own joints; solved = < 1 mm and < 0.01 rad",
        "record_seconds": rec_s,
        "run": info,
    }
    out = write_result(args.out.stem, result, path=args.out)

    rows = [
        ("frames (x2 arms)", f"{n}"),
        (
            "FK max camera error, float32 state",
            f"{result['fk_max_pos_err_m']:.2e} m / {result['fk_max_rot_err_rad']:.2e} rad",
        ),
        (
            "FK max camera error, exact qpos",
            f"{fk_err['exact_qpos/camera']['pos_m']:.2e} m / {fk_err['exact_qpos/camera']['rot_rad']:.2e} rad",
        ),
        ("FK time (all frames, 3 frames x 2 arms)", f"{result['fk_ms_median']:.1f} ms"),
        ("IK solved (< 1 mm, < 0.01 rad)", f"{100 * result['ik_success_rate']:.2f} %  (target >= 99.5 %)"),
        ("IK solves/s (batched, median)", f"{result['ik_solves_per_s']:.0f}  (target >= 2000)"),
        ("IK solves/s (4x batch, one arm)", f"{result['ik_solves_per_s_batch_x4']:.0f}"),
        ("IK pos err median / max", f"{np.median(pos_err):.1e} / {pos_err.max():.1e} m"),
        ("IK max joint change median / max", f"{np.median(joint_change):.3f} / {joint_change.max():.3f} rad"),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"kinematics benchmark ({len(per_task)} tasks, {len(eps)} expert episodes, {info['cpu_count']} CPUs)")
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")
    for task, d in per_task.items():
        print(f"  {task:<{w}}  {d['frames']} frames, IK solved {100 * d['ik_success_rate']:.2f} %")
    for task, why in skipped.items():
        print(f"  skipped {task}: {why}")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
