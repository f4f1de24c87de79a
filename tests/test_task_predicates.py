"""Each task's success predicate, set up by hand: it says yes exactly when the paper's definition holds."""

from __future__ import annotations

import mujoco
import numpy as np

import gym_dcoda
from gym_dcoda.tasks import lift_drawer, push_block, straighten_rope
from gym_dcoda.tasks.push_buttons import TRAVEL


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
