"""The project's single pose convention, and the helpers that keep every module inside it.

Convention (everything in ``lerobot_dcoda`` uses it; the simulator's ``gym_dcoda.rig`` states the same):

* world frame: z up, the table top is the plane ``z = table_height`` (0 in the bundled sim rig);
  metres and radians;
* a pose is a 4x4 homogeneous **child-to-parent** transform: ``p_parent = T @ p_child``. A camera pose
  is camera-to-world, an end-effector pose is end-effector-to-world, a mount is camera-to-flange;
* camera axes follow **OpenCV**: x right, y down, z forward (the optical axis). MuJoCo and the
  D-CODA reference code's ray maps use OpenGL axes (x right, y up, -z forward): convert with
  :func:`opengl_to_opencv` / :func:`opencv_to_opengl` at the boundary, never inside.
* a camera perturbation ``T`` (paper Sec. III-C/D) is expressed **in the camera frame**: the perturbed
  camera is ``C @ T``, and a body rigidly attached to the camera moves with it, ``E' = C T C^-1 E``.

Arrays are float64 NumPy with a batch of leading dimensions (``(..., 4, 4)``); the kinematics module
converts to torch internally.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

# Right-multiplying a camera-to-world pose by this flips the camera's y and z axes (it is its own inverse).
OPENGL_TO_OPENCV: Array = np.diag([1.0, -1.0, -1.0, 1.0])


def as_pose(pose: ArrayLike, name: str = "pose") -> Array:
    """Validate and return ``pose`` as a float64 ``(..., 4, 4)`` homogeneous transform.

    Why: a pose that is silently a 3x4, transposed or NaN corrupts every downstream label, so the
    public functions check their inputs once at the boundary.
    """
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {arr.shape}; build one with make_pose(R, t)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if not np.allclose(arr[..., 3, :], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{name} is not homogeneous: its last row must be [0, 0, 0, 1]")
    rot = arr[..., :3, :3]
    err = np.abs(np.swapaxes(rot, -1, -2) @ rot - np.eye(3)).max() if arr.size else 0.0
    if err > 1e-6:
        raise ValueError(f"{name} has a non-orthonormal rotation block (max |R^T R - I| = {err:.2e})")
    return arr


def make_pose(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> Array:
    """Stack a rotation ``(..., 3, 3)`` and a translation ``(..., 3)`` into ``(..., 4, 4)`` poses."""
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    trans = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
    batch = np.broadcast_shapes(rot.shape[:-2], trans.shape[:-1])
    out = np.zeros((*batch, 4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = trans
    out[..., 3, 3] = 1.0
    return out


def inverse(pose: ArrayLike) -> Array:
    """Inverse of rigid transforms, ``(R, t) -> (R^T, -R^T t)``: exact and cheaper than ``np.linalg.inv``."""
    pose = np.asarray(pose, dtype=np.float64)
    rt = np.swapaxes(pose[..., :3, :3], -1, -2)
    return make_pose(rt, -(rt @ pose[..., :3, 3:4])[..., 0])


def opengl_to_opencv(pose: ArrayLike) -> Array:
    """Camera-to-world pose with OpenGL camera axes -> the same camera with OpenCV axes."""
    return np.asarray(pose, dtype=np.float64) @ OPENGL_TO_OPENCV


def opencv_to_opengl(pose: ArrayLike) -> Array:
    """Camera-to-world pose with OpenCV camera axes -> OpenGL axes (e.g. for ray maps / renderers)."""
    return np.asarray(pose, dtype=np.float64) @ OPENGL_TO_OPENCV


def skew(v: ArrayLike) -> Array:
    """``(..., 3)`` vectors -> ``(..., 3, 3)`` cross-product matrices."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def axis_angle_to_matrix(rotvec: ArrayLike) -> Array:
    """Rodrigues' formula for ``(..., 3)`` rotation vectors (axis * angle, radians)."""
    rv = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(rv, axis=-1)[..., None, None]
    k = skew(rv)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def matrix_to_axis_angle(rot: ArrayLike) -> Array:
    """Rotation matrices ``(..., 3, 3)`` -> rotation vectors, robust at 0 and near pi (via quaternions)."""
    from scipy.spatial.transform import Rotation

    rot = np.asarray(rot, dtype=np.float64)
    flat = rot.reshape(-1, 3, 3)
    out = Rotation.from_matrix(flat).as_rotvec() if len(flat) else np.zeros((0, 3))
    return out.reshape(*rot.shape[:-2], 3)


def rotation_angle(rot_a: ArrayLike, rot_b: ArrayLike | None = None) -> Array:
    """Geodesic angle (radians) of ``rot_a`` or of ``rot_a^T rot_b``; numerically safe near 0."""
    ra = np.asarray(rot_a, dtype=np.float64)
    rel = ra if rot_b is None else np.swapaxes(ra, -1, -2) @ np.asarray(rot_b, dtype=np.float64)
    return np.linalg.norm(matrix_to_axis_angle(rel), axis=-1)


def random_unit_vectors(rng: np.random.Generator, n: int) -> Array:
    """``n`` directions uniform on the unit sphere (normalised Gaussians), as the paper's contactless sampling."""
    v = rng.standard_normal((n, 3))
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    while np.any(norm < 1e-12):  # measure-zero event, handled for completeness
        bad = norm[:, 0] < 1e-12
        v[bad] = rng.standard_normal((int(bad.sum()), 3))
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / norm


def random_rotations(rng: np.random.Generator, n: int, max_angle: float | None = None) -> Array:
    """``n`` rotation matrices: uniform on SO(3) (``max_angle=None``), or with a uniformly random axis and an
    angle uniform in ``[0, max_angle]`` radians."""
    if max_angle is None:
        q = rng.standard_normal((n, 4))  # uniform on S^3 -> Haar-uniform rotations
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        w, x, y, z = q.T
        return np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
            ],
            -2,
        )
    axes = random_unit_vectors(rng, n)
    return axis_angle_to_matrix(axes * rng.uniform(0.0, max_angle, (n, 1)))


def euler_xyz_to_matrix(angles: ArrayLike) -> Array:
    """Intrinsic x-y-z Euler angles ``(..., 3)`` -> ``Rx(a) Ry(b) Rz(c)`` (the contactless bound is per axis)."""
    a = np.asarray(angles, dtype=np.float64)
    rx = axis_angle_to_matrix(a[..., 0:1] * np.array([1.0, 0.0, 0.0]))
    ry = axis_angle_to_matrix(a[..., 1:2] * np.array([0.0, 1.0, 0.0]))
    rz = axis_angle_to_matrix(a[..., 2:3] * np.array([0.0, 0.0, 1.0]))
    return rx @ ry @ rz


def pose_error(pose_a: ArrayLike, pose_b: ArrayLike) -> tuple[Array, Array]:
    """Position error (m) and rotation error (rad) between two batches of poses."""
    a = np.asarray(pose_a, dtype=np.float64)
    b = np.asarray(pose_b, dtype=np.float64)
    pos = np.linalg.norm(a[..., :3, 3] - b[..., :3, 3], axis=-1)
    return pos, rotation_angle(a[..., :3, :3], b[..., :3, :3])


def wrap_to_pi(angle: ArrayLike) -> Array:
    """Wrap angles to ``[-pi, pi)``; used to pick the nearest equivalent joint solution."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi
