"""Action relabelling: frame algebra (property-based), state replacement, action modes, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_helpers import ARMS, expert_episode, kin
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_dcoda.perturb.config import PerturbConfig
from lerobot_dcoda.perturb.relabel import perturbed_camera, relabel_end_effector, relabel_episode
from lerobot_dcoda.robots.kinematics import StateError
from lerobot_dcoda.robots.poses import axis_angle_to_matrix, inverse, make_pose, pose_error

vec = st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=3, max_size=3).map(np.array)
poses_ = st.builds(lambda r, t: make_pose(axis_angle_to_matrix(r), t), vec, vec)


@settings(max_examples=100, deadline=None)
@given(c=poses_, t=poses_, e=poses_)
def test_view_and_end_effector_stay_rigidly_consistent(c: np.ndarray, t: np.ndarray, e: np.ndarray) -> None:
    """The camera is fixed to the gripper: seen from the synthesised camera C T, the relabelled
    end effector E' must sit exactly where the original E sat relative to the original camera C."""
    c2 = perturbed_camera(c, t)
    e2 = relabel_end_effector(c, t, e)
    np.testing.assert_allclose(inverse(c2) @ e2, inverse(c) @ e, atol=1e-9)
    # and the world motion of the end effector equals that of the camera
    np.testing.assert_allclose(e2 @ inverse(e), c2 @ inverse(c), atol=1e-9)


def test_world_frame_left_multiplication_is_not_consistent() -> None:
    """The reference code labels with a world-frame move (T E); for a rotated camera that disagrees with
    the synthesised view C T (FACTS.md section 2, defect 2), while C T C^-1 E agrees."""
    c = make_pose(axis_angle_to_matrix([0.0, 0.0, np.pi / 2]), [0.3, 0.0, 0.5])
    t = make_pose(None, [0.01, 0.0, 0.0])  # 1 cm along the camera's x axis = world +y here
    e = make_pose(None, [0.3, 0.1, 0.3])
    right = relabel_end_effector(c, t, e)
    np.testing.assert_allclose(right[:3, 3] - e[:3, 3], [0.0, 0.01, 0.0], atol=1e-12)
    wrong = t @ e
    assert np.abs(inverse(perturbed_camera(c, t)) @ wrong - inverse(c) @ e).max() > 1e-3


def _episode():
    ep = expert_episode(0)
    return ep["state"].astype(np.float64), ep["action"].astype(np.float64), ep["contact"]


def test_relabel_episode_replaces_every_kth_state_consistently() -> None:
    k = kin()
    state, action, contact = _episode()
    cfg = PerturbConfig(replace_every=6)
    res = relabel_episode(k, state, action, contact, cfg)
    n = len(state)
    np.testing.assert_array_equal(res.selected, np.arange(n) % 6 == 0)
    assert not (res.augmented & ~res.selected).any()
    assert res.summary()["feasible_rate"] >= 0.9
    assert (res.augmented & res.contact).any() and (res.augmented & ~res.contact).any()
    # untouched rows and the grippers are the originals; absolute actions keep the original targets
    np.testing.assert_array_equal(res.state[~res.augmented], state[~res.augmented])
    np.testing.assert_array_equal(res.state[:, [6, 13]], state[:, [6, 13]])
    np.testing.assert_array_equal(res.action, action)
    # FK of the relabelled joints puts each wrist camera exactly at the synthesised view C T
    fk = k.poses(res.state[res.augmented])
    for a in ARMS:
        pos, rot = pose_error(fk[a]["camera"], res.camera_pose[a][res.augmented])
        assert pos.max() < 1e-5 and rot.max() < 1e-5
        pos, rot = pose_error(fk[a]["end_effector"], res.end_effector_pose[a][res.augmented])
        assert pos.max() < 1e-5 and rot.max() < 1e-5
        np.testing.assert_array_equal(res.camera_pose[a][~res.augmented], res.source_camera_pose[a][~res.augmented])
    # replaced rows really moved by 1-2 cm
    moved = np.linalg.norm(
        res.camera_pose["left"][res.augmented, :3, 3] - res.source_camera_pose["left"][res.augmented, :3, 3], axis=1
    )
    assert moved.min() > 0.009 and moved.max() < 0.021
    # reproducible
    again = relabel_episode(k, state, action, contact, cfg)
    np.testing.assert_array_equal(again.state, res.state)


def test_delta_actions_point_back_to_the_original_target() -> None:
    k = kin()
    state, action, contact = _episode()
    delta = action - state  # a "target minus state" dataset
    res = relabel_episode(k, state, delta, contact, PerturbConfig(), action_mode="delta")
    rows = res.augmented
    np.testing.assert_allclose((res.state + res.action)[rows][:, :6], action[rows][:, :6], atol=1e-12)
    np.testing.assert_allclose((res.state + res.action)[rows][:, 7:13], action[rows][:, 7:13], atol=1e-12)


def test_infeasible_frames_keep_their_original_state() -> None:
    k = kin()
    state, action, contact = _episode()
    cfg = PerturbConfig(min_translation=3.0, max_translation=3.0, anneal_maxiter=3, anneal_rounds=1)
    res = relabel_episode(k, state[:13], action[:13], None, cfg)  # 3 m moves: nothing is reachable
    assert not res.augmented.any()
    np.testing.assert_array_equal(res.state, state[:13])
    assert all("IK failed" in res.reason[t] for t in np.flatnonzero(res.selected))


def test_bad_inputs() -> None:
    k = kin()
    state, action, contact = _episode()
    with pytest.raises(ValueError, match="action mode 'end_effector'"):
        relabel_episode(k, state, action, contact, action_mode="end_effector")
    with pytest.raises(StateError, match="expects"):
        relabel_episode(k, state[:, :13], action, contact)
    bad = state.copy()
    bad[5, 0] = np.nan
    with pytest.raises(StateError, match="NaN"):
        relabel_episode(k, bad, action, contact)
    with pytest.raises(ValueError, match="action has shape"):
        relabel_episode(k, state, action[:, :7], contact)
    with pytest.raises(ValueError, match="contact has"):
        relabel_episode(k, state, action, contact[:3])
