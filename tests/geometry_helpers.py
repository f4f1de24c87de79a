"""Shared, cached fixtures of the geometry tests (one env, one kinematics object, a few expert episodes)."""

from __future__ import annotations

import functools

import mujoco
import numpy as np

from lerobot_dcoda.robots.kinematics import BimanualKinematics

ARMS = ("left", "right")


@functools.lru_cache(maxsize=1)
def kin() -> BimanualKinematics:
    return BimanualKinematics("dcoda_bimanual_ur5e")


@functools.lru_cache(maxsize=1)
def env():
    from gym_dcoda import make_env

    e = make_env("coordinated_lift_ball", render_images=False)
    e.reset(seed=0)
    return e


def set_arm_joints(e, q_left: np.ndarray, q_right: np.ndarray) -> np.ndarray:
    """Put both arms at the given joints, run FK in MuJoCo, and return the float64 14-dim state."""
    for arm, q in zip(ARMS, (q_left, q_right), strict=True):
        e.data.qpos[e.arm_qpos_adr[arm]] = q
    mujoco.mj_forward(e.model, e.data)
    return np.r_[q_left, 0.0, q_right, 0.0]


@functools.lru_cache(maxsize=4)
def expert_episode(seed: int = 0) -> dict[str, np.ndarray]:
    """A scripted coordinated_lift_ball episode: states (float32, as a dataset stores them), actions,
    per-arm contact flags, and the simulator's wrist-camera poses of every frame."""
    e = env()
    e.reset(seed=seed)
    expert = e.task.make_expert(e)
    out: dict[str, list] = {"state": [], "action": [], "contact": [], "cam_left": [], "cam_right": []}
    for _ in range(e.task.max_episode_steps):
        out["state"].append(e.joint_state())
        touch = e.gripper_object_contact()
        out["contact"].append([touch[a] for a in ARMS])
        out["cam_left"].append(e.camera_pose("left_wrist"))
        out["cam_right"].append(e.camera_pose("right_wrist"))
        act = expert.act()
        out["action"].append(act)
        _, _, terminated, _, _ = e.step(act)
        if terminated:
            break
    return {k: np.asarray(v) for k, v in out.items()}
