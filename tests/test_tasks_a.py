"""Lift tray, push box and dual push buttons: experts succeed, predicates are honest, resets are seeded."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_dcoda
from gym_dcoda.base_env import BimanualUR5eEnv
from gym_dcoda.tasks.push_buttons import TRAVEL

NAMES = ("coordinated_lift_tray", "coordinated_push_box", "dual_push_buttons")
SEEDS = (0, 17, 42)


@pytest.fixture(scope="module", params=NAMES)
def env(request) -> Iterator[BimanualUR5eEnv]:
    # physics only: the experts and predicates need no pixels
    e = gym_dcoda.make_env(request.param, render_images=False)
    yield e
    e.close()


def _run_expert(env: BimanualUR5eEnv, seed: int) -> tuple[bool, int]:
    env.reset(seed=seed)
    expert = env.task.make_expert(env)
    for t in range(env.task.max_episode_steps):
        _, reward, terminated, truncated, info = env.step(expert.act())
        assert np.all(np.isfinite(env.data.qpos)), "physics blew up"
        if terminated:
            assert reward == 1.0 and info["is_success"]
            return True, t + 1
    return False, env.task.max_episode_steps


@pytest.mark.parametrize("seed", SEEDS)
def test_expert_succeeds(env, seed):
    ok, steps = _run_expert(env, seed)
    assert ok, f"{env.task.name} expert failed on seed {seed}"
    assert steps <= env.task.max_episode_steps <= 150


def test_expert_touches_the_objects(env):
    env.reset(seed=SEEDS[0])
    expert = env.task.make_expert(env)
    touched = {"left": False, "right": False}
    for _ in range(env.task.max_episode_steps):
        *_, terminated, _, info = env.step(expert.act())
        touched = {a: touched[a] or info["contact"][a] for a in touched}
        if terminated:
            break
    assert touched == {"left": True, "right": True}


@pytest.mark.parametrize("seed", (0, 1, 2, 3, 4, 5, 6, 7))
def test_not_successful_right_after_reset(env, seed):
    env.reset(seed=seed)
    assert not env.task.is_success(env)
    _, reward, terminated, _, info = env.step(env.home_action())
    assert not terminated and reward == 0.0 and not info["is_success"]


def test_reset_is_deterministic_under_a_seed(env):
    env.reset(seed=5)
    a = env.sim_state()
    env.reset(seed=6)
    b = env.sim_state()
    env.reset(seed=5)
    np.testing.assert_array_equal(a, env.sim_state())
    assert not np.array_equal(a, b)


def test_sim_state_round_trip_restores_the_layout(env):
    # target areas and button housings are mocap bodies: the stored state must carry them
    env.reset(seed=3)
    state, mocap = env.sim_state(), env.data.mocap_pos.copy()
    env.reset(seed=4)
    env.set_sim_state(state)
    np.testing.assert_array_equal(env.data.mocap_pos, mocap)
    np.testing.assert_array_equal(env.sim_state(), state)


@pytest.mark.parametrize("depth", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_check_env_passes(name, depth):
    env = gym.make(f"gym_dcoda/{gym_dcoda.gym_name(name)}", depth=depth, wrist_size=32, front_size=32)
    check_env(env.unwrapped)
    env.close()


# ------------------------------------------------------------------ predicates
def test_buttons_need_red_and_blue_together():
    env = gym_dcoda.make_env("dual_push_buttons", render_images=False)
    env.reset(seed=0)

    def press(**depth: float) -> bool:
        for c in ("red", "green", "blue"):
            env.data.joint(f"button_{c}_press").qpos[0] = -depth.get(c, 0.0)
        mujoco.mj_forward(env.model, env.data)
        return env.task.is_success(env)

    assert not press(red=TRAVEL)
    assert not press(blue=TRAVEL, green=TRAVEL)
    assert not press(red=0.2 * TRAVEL, blue=TRAVEL)
    assert press(red=TRAVEL, blue=0.8 * TRAVEL)
    # red is always on the left arm's side of blue, with room for both arms
    for seed in range(20):
        layout = env.task.sample_layout(np.random.default_rng(seed))
        assert layout["blue"][1] - layout["red"][1] >= 0.14
    env.close()


def test_tray_needs_item_on_top_and_both_lifted():
    env = gym_dcoda.make_env("coordinated_lift_tray", render_images=False)
    env.reset(seed=0)
    m, d = env.model, env.data
    tray = m.jnt_qposadr[m.joint("tray_joint").id]
    item = m.jnt_qposadr[m.joint("tray_item_joint").id]
    rest = d.qpos[item + 2]

    def place(tray_z: float, item_dxyz) -> bool:
        d.qpos[tray + 2] = tray_z
        d.qpos[item : item + 3] = d.qpos[tray : tray + 3] + np.array(item_dxyz) + (0, 0, rest)
        mujoco.mj_forward(m, d)
        return env.task.is_success(env)

    assert place(0.2, (0, 0, 0))
    assert not place(0.1, (0, 0, 0))  # not high enough
    assert not place(0.2, (0, 0.15, 0))  # item beside the tray, e.g. hanging from a finger
    assert not place(0.2, (0, 0, 0.1))  # item lifted off the tray
    env.close()


def test_box_must_be_inside_the_target():
    env = gym_dcoda.make_env("coordinated_push_box", render_images=False)
    env.reset(seed=0)
    m, d = env.model, env.data
    adr = m.jnt_qposadr[m.joint("push_box_joint").id]
    target = env.task.target_pos(env)

    def put(dx: float) -> bool:
        d.qpos[adr : adr + 2] = target[:2] + (dx, 0)
        d.qpos[adr + 3 : adr + 7] = (1, 0, 0, 0)
        mujoco.mj_forward(m, d)
        return env.task.is_success(env)

    assert put(0.0)
    assert not put(0.05)  # centre on the patch, but the box sticks out of it
    env.close()
