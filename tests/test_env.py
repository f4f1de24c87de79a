"""The gymnasium environment: API, determinism, cameras and the honest-vision scene properties."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_dcoda
from gym_dcoda import rig
from gym_dcoda.base_env import CAMERAS


def test_every_task_is_registered_under_gym_dcoda():
    for name in gym_dcoda.TASKS:
        assert f"gym_dcoda/{gym_dcoda.gym_name(name)}" in gym.registry
    assert "gym_dcoda/CoordinatedLiftBall-v0" in gym.registry


def test_env_config_names_the_env_cameras():
    from lerobot_dcoda.env_plugin import configuration_dcoda

    assert configuration_dcoda.CAMERAS == CAMERAS


def test_unknown_task_lists_the_tasks():
    with pytest.raises(ValueError, match="coordinated_lift_ball"):
        gym_dcoda.make_env("juggle")


@pytest.mark.parametrize("depth", [False, True])
def test_check_env_passes(depth):
    env = gym.make("gym_dcoda/CoordinatedLiftBall-v0", depth=depth)
    check_env(env.unwrapped)
    env.close()


def test_observation_layout_and_action_space():
    env = gym_dcoda.make_env("coordinated_lift_ball", depth=True, wrist_size=96, front_size=64)
    obs, info = env.reset(seed=3)
    assert set(obs["pixels"]) == set(CAMERAS)
    assert obs["pixels"]["left_wrist"].shape == (96, 96, 3) and obs["pixels"]["front"].shape == (64, 64, 3)
    assert obs["depth"]["left_wrist"].shape == (96, 96, 1)
    assert obs["agent_pos"].shape == (14,)
    assert env.action_space.shape == (14,)
    np.testing.assert_allclose(obs["agent_pos"][:6], rig.HOME_QPOS, atol=0.02)
    assert set(info["contact"]) == {"left", "right"}
    env.close()


def test_front_size_zero_leaves_the_front_camera_out():
    """Evaluation of a wrist-camera policy skips the most expensive render; the videos show both wrists."""
    from lerobot_dcoda.env_plugin.configuration_dcoda import DcodaEnvConfig

    env = gym_dcoda.make_env("coordinated_lift_ball", wrist_size=48, front_size=0)
    obs, _ = env.reset(seed=3)
    assert set(obs["pixels"]) == {"left_wrist", "right_wrist"}
    assert set(env.observation_space["pixels"].spaces) == {"left_wrist", "right_wrist"}
    obs, *_ = env.step(env.home_action())
    frame = env.render()
    assert frame.shape == (48, 96, 3)
    np.testing.assert_array_equal(frame[:, :48], obs["pixels"]["left_wrist"])
    np.testing.assert_array_equal(frame[:, 48:], obs["pixels"]["right_wrist"])
    env.close()

    cfg = DcodaEnvConfig(task="coordinated_lift_ball", wrist_size=48, front_size=0)
    assert "pixels/front" not in cfg.features and "pixels/front" not in cfg.features_map
    assert cfg.features["pixels/left_wrist"].shape == (48, 48, 3)
    with pytest.raises(ValueError, match="front_size >= 0"):
        gym_dcoda.make_env("coordinated_lift_ball", front_size=-1)


def test_wrist_render_size_gives_the_downscaled_large_render():
    """A policy trained on 64 px views downscaled from 128 px recordings is evaluated on the same pixels."""
    import cv2

    from lerobot_dcoda.env_plugin.configuration_dcoda import DcodaEnvConfig

    small = gym_dcoda.make_env("coordinated_lift_ball", wrist_size=32, front_size=0, wrist_render_size=64)
    large = gym_dcoda.make_env("coordinated_lift_ball", wrist_size=64, front_size=0)
    native = gym_dcoda.make_env("coordinated_lift_ball", wrist_size=32, front_size=0)
    for env in (small, large, native):
        env.reset(seed=5)
    for _ in range(3):
        act = small.home_action()
        obs, *_ = small.step(act)
        ref, *_ = large.step(act)
        nat, *_ = native.step(act)
        assert small.observation_space["pixels"]["left_wrist"].shape == (32, 32, 3)
        for cam in ("left_wrist", "right_wrist"):
            want = cv2.resize(ref["pixels"][cam], (32, 32), interpolation=cv2.INTER_AREA)
            np.testing.assert_array_equal(obs["pixels"][cam], want)
        # the reason the option exists: a native small render is another image
        assert np.abs(nat["pixels"]["left_wrist"].astype(int) - obs["pixels"]["left_wrist"]).mean() > 1.0
    for env in (small, large, native):
        env.close()
    cfg = DcodaEnvConfig(task="coordinated_lift_ball", wrist_size=32, front_size=0, wrist_render_size=64)
    assert cfg.gym_kwargs["wrist_render_size"] == 64
    assert cfg.features["pixels/left_wrist"].shape == (32, 32, 3)
    with pytest.raises(ValueError, match="wrist_render_size"):
        gym_dcoda.make_env("coordinated_lift_ball", wrist_size=64, wrist_render_size=32)
    with pytest.raises(ValueError, match="RGB observations only"):
        gym_dcoda.make_env("coordinated_lift_ball", wrist_size=32, wrist_render_size=64, depth=True)


def test_reset_is_deterministic_under_a_seed():
    env = gym_dcoda.make_env("coordinated_lift_ball")
    a, _ = env.reset(seed=11)
    s1 = env.sim_state()
    b, _ = env.reset(seed=11)
    np.testing.assert_array_equal(s1, env.sim_state())
    np.testing.assert_array_equal(a["pixels"]["left_wrist"], b["pixels"]["left_wrist"])
    c, _ = env.reset(seed=12)
    assert not np.array_equal(s1, env.sim_state())
    env.close()


def test_wrist_views_are_textured_and_lights_do_not_follow_the_camera():
    env = gym_dcoda.make_env("coordinated_lift_ball")
    obs, _ = env.reset(seed=0)
    assert env.model.vis.headlight.active == 0
    # Every light hangs in the world body: none moves with an arm.
    assert all(env.model.light_bodyid[i] == 0 for i in range(env.model.nlight))
    top = obs["pixels"]["left_wrist"][:48].astype(float)  # upper image: scene, not gripper
    assert top.std() > 8.0, "wrist view of the table should be textured, not a uniform colour"
    env.close()


def test_camera_pose_is_opencv_and_sees_the_fingers():
    """The pinch point (between the fingertips) must project inside the lower half of its wrist image."""
    env = gym_dcoda.make_env("coordinated_lift_ball")
    env.reset(seed=0)
    intr = rig.intrinsics(128, 128, rig.WRIST_FOVY_DEG)
    for arm in rig.ARMS:
        cam = env.camera_pose(f"{arm}_wrist")
        np.testing.assert_allclose(cam[:3, :3] @ cam[:3, :3].T, np.eye(3), atol=1e-9)
        p = np.linalg.inv(cam) @ np.r_[env.data.site_xpos[env.pinch_site[arm]], 1.0]
        assert p[2] > 0, "OpenCV camera looks along +z"
        u = intr["fx"] * p[0] / p[2] + intr["cx"]
        v = intr["fy"] * p[1] / p[2] + intr["cy"]
        assert 0 <= u < 128 and 64 <= v < 128, (u, v)
    env.close()


def test_sim_state_round_trip_re_renders_the_same_frame():
    env = gym_dcoda.make_env("coordinated_lift_ball")
    env.reset(seed=5)
    expert = env.task.make_expert(env)
    for _ in range(40):
        obs, *_ = env.step(expert.act())
    state = env.sim_state()
    env.reset(seed=6)
    env.set_sim_state(state)
    np.testing.assert_array_equal(env.render_camera("left_wrist"), obs["pixels"]["left_wrist"])
    env.close()


def test_lift_ball_expert_succeeds_and_touches_the_ball():
    env = gym_dcoda.make_env("coordinated_lift_ball", render_images=False)
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        assert not env.task.is_success(env)
        expert = env.task.make_expert(env)
        touched = success = False
        for _ in range(env.task.max_episode_steps):
            _, _, terminated, _, info = env.step(expert.act())
            touched |= info["contact"]["left"] and info["contact"]["right"]
            if terminated:
                success = info["is_success"]
                break
        assert success and touched, seed


def test_nan_action_is_rejected():
    env = gym_dcoda.make_env("coordinated_lift_ball", render_images=False)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(14, np.nan))


def test_single_pass_rgbd_matches_mujoco_renderer():
    """The one-rasterisation RGB-D path must equal mujoco.Renderer's separate RGB and depth passes."""
    env = gym_dcoda.make_env("coordinated_lift_ball", depth=True)
    obs, _ = env.reset(seed=2)
    for cam in ("left_wrist", "right_wrist"):
        np.testing.assert_array_equal(obs["pixels"][cam], env.render_camera(cam))
        ref = env.render_camera(cam, depth=True)
        np.testing.assert_allclose(obs["depth"][cam], ref, rtol=2e-3, atol=1e-3)
    env.close()


def test_missing_gl_backend_gives_one_clear_message():
    """Forcing OSMesa: where libOSMesa is absent (as here) the error must say what to install."""
    import ctypes.util
    import os
    import subprocess
    import sys

    code = (
        "import gym_dcoda\n"
        "env = gym_dcoda.make_env('coordinated_lift_ball', wrist_size=32, front_size=32)\n"
        "obs, _ = env.reset(seed=0)\n"
        "print('RENDERED', obs['pixels']['left_wrist'].shape)\n"
    )
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    if ctypes.util.find_library("OSMesa") is None:
        assert proc.returncode != 0
        assert "RenderBackendError" in proc.stderr and "libosmesa6" in proc.stderr, proc.stderr[-2000:]
    else:
        assert proc.returncode == 0 and "RENDERED (32, 32, 3)" in proc.stdout, proc.stderr[-2000:]
