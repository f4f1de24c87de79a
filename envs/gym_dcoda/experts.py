"""Scripted experts: end-effector waypoints, interpolated per control step, solved by IK.

Why MuJoCo's own Jacobians here (and not the project's pytorch-kinematics IK): the expert
only has to produce good demonstrations inside the simulator; it runs on the exact model
with a scratch ``MjData`` and never touches the env's physics state. Arms are synchronised
by construction: both arms' segments share their durations.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from . import rig


def frame_from_axes(approach, opening) -> np.ndarray:
    """Rotation whose z is the gripper approach axis and y the finger-opening axis (2F-85 frame)."""
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(opening, float)
    y = y - z * (y @ z)
    y = y / np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def _rot_err(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle vector taking ``current`` to ``target`` (world frame)."""
    q_t, q_c, q_e = np.empty(4), np.empty(4), np.empty(4)
    mujoco.mju_mat2Quat(q_t, target.ravel())
    mujoco.mju_mat2Quat(q_c, current.ravel())
    q_ci = np.empty(4)
    mujoco.mju_negQuat(q_ci, q_c)
    mujoco.mju_mulQuat(q_e, q_t, q_ci)
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q_e, 1.0)
    return v


class ArmIK:
    """Damped least squares on one arm's 6 joints, on a private copy of the model state."""

    def __init__(self, env, arm: str) -> None:
        self.m = env.model
        self.d = mujoco.MjData(env.model)
        self.qadr = env.arm_qpos_adr[arm]
        self.dadr = env.arm_dof_adr[arm]
        self.site = env.pinch_site[arm]
        home = np.asarray(rig.HOME_QPOS)
        rng = self.m.jnt_range[[self.m.dof_jntid[i] for i in self.dadr]]
        self.lo = np.maximum(rng[:, 0], home - rig.EXPERT_JOINT_WINDOW)
        self.hi = np.minimum(rng[:, 1], home + rig.EXPERT_JOINT_WINDOW)
        self.jacp = np.zeros((3, self.m.nv))
        self.jacr = np.zeros((3, self.m.nv))

    def solve(self, q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, iters: int = 40, damping: float = 1e-3):
        q = np.array(q0, float)
        for _ in range(iters):
            self.d.qpos[self.qadr] = q
            mujoco.mj_kinematics(self.m, self.d)
            mujoco.mj_comPos(self.m, self.d)
            err = np.r_[pos - self.d.site_xpos[self.site], _rot_err(rot, self.d.site_xmat[self.site].reshape(3, 3))]
            if np.linalg.norm(err[:3]) < 1e-4 and np.linalg.norm(err[3:]) < 1e-3:
                break
            mujoco.mj_jacSite(self.m, self.d, self.jacp, self.jacr, self.site)
            j = np.vstack([self.jacp[:, self.dadr], self.jacr[:, self.dadr]])
            dq = j.T @ np.linalg.solve(j @ j.T + damping * np.eye(6), err)
            q = np.clip(q + dq, self.lo, self.hi)
        return q, float(np.linalg.norm(err[:3]))


@dataclass
class Waypoint:
    """Both arms' pinch-point targets at the end of a segment lasting ``steps`` control steps."""

    steps: int
    left: tuple[np.ndarray, np.ndarray]
    right: tuple[np.ndarray, np.ndarray]
    grip_left: float
    grip_right: float


class WaypointExpert:
    """Follows a list of :class:`Waypoint`; a ``planner(env)`` can append more when it runs out."""

    def __init__(self, env, waypoints: list[Waypoint], hold_steps: int = 1000) -> None:
        self.env = env
        self.ik = {a: ArmIK(env, a) for a in rig.ARMS}
        self.waypoints = list(waypoints)
        self.hold_steps = hold_steps
        act = env._last_action.astype(float)
        self.q = {a: act[7 * i : 7 * i + 6].copy() for i, a in enumerate(rig.ARMS)}
        self.grip = {a: float(act[7 * i + 6]) for i, a in enumerate(rig.ARMS)}
        self.start = {a: self._fk(a, self.q[a]) for a in rig.ARMS}
        self.seg = 0
        self.t = 0

    def _fk(self, arm: str, q: np.ndarray):
        ik = self.ik[arm]
        ik.d.qpos[ik.qadr] = q
        mujoco.mj_kinematics(ik.m, ik.d)
        return ik.d.site_xpos[ik.site].copy(), ik.d.site_xmat[ik.site].reshape(3, 3).copy()

    @property
    def done(self) -> bool:
        return self.seg >= len(self.waypoints)

    def act(self) -> np.ndarray:
        if not self.done:
            wp = self.waypoints[self.seg]
            self.t += 1
            s = min(1.0, self.t / wp.steps)
            s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
            for arm, goal, g in (("left", wp.left, wp.grip_left), ("right", wp.right, wp.grip_right)):
                p0, r0 = self.start[arm]
                pos = (1 - s) * p0 + s * goal[0]
                rot = _slerp(r0, goal[1], s)
                self.q[arm], _ = self.ik[arm].solve(self.q[arm], pos, rot)
                self.grip[arm] = g
            if self.t >= wp.steps:
                self.start = {"left": wp.left, "right": wp.right}
                self.seg += 1
                self.t = 0
        return np.r_[self.q["left"], self.grip["left"], self.q["right"], self.grip["right"]].astype(np.float32)


def _slerp(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    v = _rot_err(r1, r0)
    out_q, q0, dq = np.empty(4), np.empty(4), np.empty(4)
    mujoco.mju_mat2Quat(q0, r0.ravel())
    mujoco.mju_axisAngle2Quat(dq, v / (np.linalg.norm(v) + 1e-12), float(np.linalg.norm(v)) * s)
    mujoco.mju_mulQuat(out_q, dq, q0)
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, out_q)
    return mat.reshape(3, 3)
