"""The pose convention helpers (lerobot_dcoda.robots.poses)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_dcoda.robots import poses

vec3 = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=3, max_size=3).map(np.array)


@settings(max_examples=60, deadline=None)
@given(rv=vec3, t=vec3)
def test_inverse_is_exact(rv: np.ndarray, t: np.ndarray) -> None:
    pose = poses.make_pose(poses.axis_angle_to_matrix(rv), t)
    np.testing.assert_allclose(poses.inverse(pose) @ pose, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(poses.inverse(pose), np.linalg.inv(pose), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(rv=vec3)
def test_axis_angle_round_trip(rv: np.ndarray) -> None:
    angle = np.linalg.norm(rv)
    if angle > np.pi - 1e-3:  # axis-angle is ambiguous at pi; the matrix is the same either way
        rv = rv / angle * (np.pi - 1e-3)
    rot = poses.axis_angle_to_matrix(rv)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(poses.matrix_to_axis_angle(rot), rv, atol=1e-9)


def test_opengl_opencv_flip_is_involution() -> None:
    rng = np.random.default_rng(0)
    pose = poses.make_pose(poses.random_rotations(rng, 5), rng.normal(size=(5, 3)))
    cv = poses.opengl_to_opencv(pose)
    np.testing.assert_allclose(poses.opencv_to_opengl(cv), pose)
    # OpenCV looks along +z, OpenGL along -z: the optical axes agree in the world.
    np.testing.assert_allclose(cv[:, :3, 2], -pose[:, :3, 2])
    np.testing.assert_allclose(cv[:, :3, 1], -pose[:, :3, 1])
    np.testing.assert_allclose(cv[:, :3, 3], pose[:, :3, 3])


def test_random_rotations_are_rotations_and_bounded() -> None:
    rng = np.random.default_rng(1)
    rots = poses.random_rotations(rng, 200)
    np.testing.assert_allclose(np.swapaxes(rots, 1, 2) @ rots, np.broadcast_to(np.eye(3), rots.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rots), 1.0)
    small = poses.random_rotations(rng, 200, max_angle=0.1)
    assert poses.rotation_angle(small).max() <= 0.1 + 1e-12
    dirs = poses.random_unit_vectors(rng, 4000)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert np.abs(dirs.mean(0)).max() < 0.05  # no preferred direction


def test_euler_and_wrap() -> None:
    r = poses.euler_xyz_to_matrix(np.array([0.1, -0.2, 0.3]))
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(r, Rotation.from_euler("XYZ", [0.1, -0.2, 0.3]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(poses.wrap_to_pi([np.pi + 0.1, -np.pi - 0.1, 0.2]), [-np.pi + 0.1, np.pi - 0.1, 0.2])


@pytest.mark.parametrize(
    ("bad", "msg"),
    [
        (np.eye(3), "shape"),
        (np.full((4, 4), np.nan), "NaN"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.r_[np.eye(4)[:3], [[1.0, 0, 0, 1]]], "homogeneous"),
    ],
)
def test_as_pose_rejects_bad_poses(bad: np.ndarray, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        poses.as_pose(bad)
