"""Scripted-expert episodes recorded in the simulator (no rendering): the benchmarks' ground truth."""

from __future__ import annotations

from typing import Any

import numpy as np

ARMS = ("left", "right")


def record(task: str, episodes: int, seed: int = 0, successful_only: bool = True) -> list[dict[str, Any]]:
    """``episodes`` expert runs of ``task``: float32 states (as a dataset stores them), actions, per-arm
    gripper-object contact, wrist-camera / end-effector / flange poses from MuJoCo, and exact float64 joints."""
    from gym_dcoda import make_env

    env = make_env(task, render_images=False)
    out: list[dict[str, Any]] = []
    attempt = 0
    while len(out) < episodes and attempt < 3 * episodes:
        env.reset(seed=seed + attempt)
        attempt += 1
        expert = env.task.make_expert(env)
        rec: dict[str, list] = {k: [] for k in ("state", "qpos", "action", "contact", "camera", "ee", "flange")}
        success = False
        for _ in range(env.task.max_episode_steps):
            rec["state"].append(env.joint_state())
            rec["qpos"].append(np.concatenate([env.data.qpos[env.arm_qpos_adr[a]] for a in ARMS]))
            touch = env.step_contact()
            rec["contact"].append([touch[a] for a in ARMS])
            rec["camera"].append([env.camera_pose(f"{a}_wrist") for a in ARMS])
            rec["ee"].append([env.site_pose(env.pinch_site[a]) for a in ARMS])
            rec["flange"].append([env.site_pose(env.flange_site[a]) for a in ARMS])
            act = expert.act()
            rec["action"].append(act)
            _, _, terminated, _, info = env.step(act)
            if terminated:
                success = bool(info.get("is_success", terminated))
                break
        if success or not successful_only:
            ep = {k: np.asarray(v) for k, v in rec.items()}
            ep["seed"] = seed + attempt - 1
            ep["success"] = success
            out.append(ep)
    env.close()
    return out
