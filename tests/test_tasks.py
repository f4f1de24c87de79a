"""Every simulator task: the expert succeeds, predicates are honest, resets are seeded, the API checks pass."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_dcoda
from gym_dcoda.base_env import BimanualUR5eEnv

NAMES = tuple(sorted(gym_dcoda.TASKS))
SEEDS = (0, 23, 41)


def test_all_seven_paper_tasks_exist():
    assert set(NAMES) == {
        "coordinated_lift_ball", "coordinated_lift_tray", "coordinated_push_box", "dual_push_buttons",
        "bimanual_straighten_rope", "lift_drawer", "push_block",
    }  # fmt: skip


@pytest.fixture(scope="module", params=NAMES)
def env(request) -> Iterator[BimanualUR5eEnv]:
    # physics only: the experts and predicates need no pixels
    e = gym_dcoda.make_env(request.param, render_images=False)
    yield e
    e.close()


def _run_expert(env: BimanualUR5eEnv, seed: int) -> tuple[bool, int, dict[str, bool]]:
    env.reset(seed=seed)
    expert = env.task.make_expert(env)
    touched = {"left": False, "right": False}
    for t in range(env.task.max_episode_steps):
        _, reward, terminated, _, info = env.step(expert.act())
        assert np.all(np.isfinite(env.data.qpos)), "physics blew up"
        assert np.abs(env.data.qvel).max() < 50.0, "physics is unstable"
        touched = {a: touched[a] or info["contact"][a] for a in touched}
        if terminated:
            assert reward == 1.0 and info["is_success"]
            return True, t + 1, touched
    return False, env.task.max_episode_steps, touched


@pytest.mark.parametrize("seed", SEEDS)
def test_expert_succeeds_with_both_arms(env, seed):
    ok, steps, touched = _run_expert(env, seed)
    assert ok, f"{env.task.name} expert failed on seed {seed}"
    assert steps <= env.task.max_episode_steps <= 150
    assert touched == {"left": True, "right": True}, "both grippers must touch the object"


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


def test_objects_rest_on_the_table_after_reset(env):
    # nothing spawns inside the table or another body: after the settling steps all is still
    for seed in range(5):
        env.reset(seed=seed)
        bodies = [env.model.body(b).id for b in env.task.object_bodies]
        # body origins may sit on their bottom face (the tray): allow contact penetration, not tunnelling
        assert np.all(env.data.xpos[bodies, 2] > -0.005)
        assert np.abs(env.data.qvel).max() < 0.05


@pytest.mark.parametrize("depth", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_check_env_passes(name, depth):
    env = gym.make(f"gym_dcoda/{gym_dcoda.gym_name(name)}", depth=depth, wrist_size=32, front_size=32)
    check_env(env.unwrapped)
    env.close()
