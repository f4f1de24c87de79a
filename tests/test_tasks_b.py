"""Straighten rope, lift drawer and push block: experts succeed, predicates are honest, resets are seeded."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_dcoda
from gym_dcoda.base_env import BimanualUR5eEnv
from gym_dcoda.tasks import lift_drawer, push_block, straighten_rope

NAMES = ("bimanual_straighten_rope", "lift_drawer", "push_block")
SEEDS = (0, 23, 41)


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
    # the rope's target areas are mocap bodies: the stored state must carry them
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
        assert np.all(env.data.xpos[bodies, 2] > 0.0)
        assert np.abs(env.data.qvel).max() < 0.05


@pytest.mark.parametrize("depth", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_check_env_passes(name, depth):
    env = gym.make(f"gym_dcoda/{gym_dcoda.gym_name(name)}", depth=depth, wrist_size=32, front_size=32)
    check_env(env.unwrapped)
    env.close()


# ------------------------------------------------------------------ predicates
def test_rope_needs_both_ends_in_their_own_areas():
    env = gym_dcoda.make_env("bimanual_straighten_rope", render_images=False)
    env.reset(seed=0)
    task, m, d = env.task, env.model, env.data

    def ends_at(left_xyz, right_xyz) -> bool:
        # lay the rope straight along y from the left point, then move the right target under the right end
        adr = m.jnt_qposadr[m.joint("rope_joint").id]
        d.qpos[adr : adr + 7] = [*left_xyz, np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
        for i in range(1, straighten_rope.N_LINKS):
            for tag in ("yaw", "pitch"):
                d.qpos[m.jnt_qposadr[m.joint(f"rope_{tag}_{i}").id]] = 0.0
        mujoco.mj_forward(m, d)
        d.mocap_pos[m.body("target_left").mocapid[0]] = (*left_xyz[:2], 0.0005)
        d.mocap_pos[m.body("target_right").mocapid[0]] = (*right_xyz[:2], 0.0005)
        mujoco.mj_forward(m, d)
        return task.is_success(env)

    r = straighten_rope.RADIUS
    length = straighten_rope.LENGTH
    assert ends_at((0, -0.2, r), (0, -0.2 + length, r))
    assert not ends_at((0, -0.2, r), (0.1, -0.2 + length, r))  # right end outside its area
    assert not ends_at((0, -0.2, 0.1), (0, -0.2 + length, 0.1))  # held above the areas
    # swapped ends do not count: the blue end belongs in the blue (left) area
    env.reset(seed=0)
    left, right = task.end_pos(env, "left"), task.end_pos(env, "right")
    d.mocap_pos[m.body("target_left").mocapid[0]] = (*right[:2], 0.0005)
    d.mocap_pos[m.body("target_right").mocapid[0]] = (*left[:2], 0.0005)
    mujoco.mj_forward(m, d)
    assert not task.is_success(env)
    env.close()


def test_rope_layouts_always_leave_work_to_do():
    # the layout sampler rejects placements with an end in (or next to) its area; it must
    # always find one (an earlier version looped forever on seed 67)
    task = straighten_rope.BimanualStraightenRope()
    for seed in range(300):
        heading, start, _, tgt = task.sample_layout(np.random.default_rng(seed))
        assert len(heading) == straighten_rope.N_LINKS
        assert start[1] < tgt["right"][1] and tgt["left"][1] < tgt["right"][1]


def test_drawer_must_be_lifted_high_enough():
    env = gym_dcoda.make_env("lift_drawer", render_images=False)
    env.reset(seed=0)
    m, d = env.model, env.data
    adr = m.jnt_qposadr[m.joint("drawer_joint").id]
    rest = d.qpos[adr + 2]
    d.qpos[adr + 2] = rest + lift_drawer.LIFT - 0.01
    mujoco.mj_forward(m, d)
    assert not env.task.is_success(env)
    d.qpos[adr + 2] = rest + lift_drawer.LIFT + 0.01
    mujoco.mj_forward(m, d)
    assert env.task.is_success(env)
    env.close()


def test_block_must_cross_the_front_line():
    env = gym_dcoda.make_env("push_block", render_images=False)
    env.reset(seed=0)
    m, d = env.model, env.data
    adr = m.jnt_qposadr[m.joint("block_joint").id]
    assert d.qpos[adr] < push_block.FRONT_LINE - 0.1  # spawned well behind it
    d.qpos[adr] = push_block.FRONT_LINE + 0.01
    mujoco.mj_forward(m, d)
    assert env.task.is_success(env)
    d.qpos[adr + 2] = 0.3  # lifted over the line does not count as pushed
    mujoco.mj_forward(m, d)
    assert not env.task.is_success(env)
    env.close()
