"""Coordinated Push Box (paper §IV-A, "Coordinated Push Box Easy"): both arms push a large box into a target area.

The paper spawns the box and the target area in a 0.59 x 0.82 m region, 90% (per side) of
PerAct2's 0.65 x 0.91 m workspace, rotates the box by up to 4 degrees and counts a success when
the box reaches the target area. Scaled to this table (the lift-ball region is 0.24 x 0.16 m):
the lateral range is 90% of +-0.08 m, i.e. +-0.072 m; the box starts in the front half of the
table (x in [0, 0.10] m, +x towards the front camera) and the target in the back half (x in
[-0.20, -0.10] m), laterally within +-0.04 m of the box, so that a push along -x, at most ~20
degrees oblique, reaches it. "Reaches the target" is the box centre inside the flat target patch.

The box is too long for one gripper to push straight: each arm pushes near one end of its front
face with closed fingers; pushing both ends together also undoes the initial yaw.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert
from ..scene import add_target_area
from .lift_tray import grasp_frame

BOX_HALF = (0.05, 0.15, 0.04)
TARGET_HALF = (0.08, 0.19)  # a little larger than the box footprint
MAX_YAW_DEG = 4.0
PUSH_Y = 0.10  # contact points along the front face, from the box centre
PUSH_Z = 0.05  # pinch height while pushing: the closed fingertips reach ~2 cm lower, still clear of the table
SIDES = (("left", -1), ("right", 1))  # each arm pushes the end of the box on its own side
FINGER_OFFSET = 0.016  # pinch point to the fingers' front surface (2F-85 pads, closed)


class CoordinatedPushBox(Task):
    """Push a large box into the green target area, one gripper at each end of its front face."""

    name = "coordinated_push_box"
    description = "Push the box into the green target area with both arms."
    max_episode_steps = 110
    object_bodies = ("push_box",)
    box_low = np.array([0.0, -0.072])
    box_high = np.array([0.10, 0.072])
    target_x = (-0.20, -0.10)
    target_dy = 0.04

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="push_box", rgba=(0.7, 0.15, 0.55, 1))
        add_target_area(spec, "push_target", TARGET_HALF, (0.1, 0.75, 0.2, 1))
        box = spec.worldbody.add_body(name="push_box", pos=(0, 0, BOX_HALF[2]))
        box.add_freejoint(name="push_box_joint")
        box.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX_HALF, mass=0.4, material="push_box", friction=(0.8, 0.01, 0.001)
        )

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        xy = rng.uniform(self.box_low, self.box_high)
        yaw = np.radians(rng.uniform(-MAX_YAW_DEG, MAX_YAW_DEG))
        ty = np.clip(xy[1] + rng.uniform(-self.target_dy, self.target_dy), self.box_low[1], self.box_high[1])
        tx = rng.uniform(*self.target_x)
        m, d = env.model, env.data
        env.place_free_body("push_box_joint", (xy[0], xy[1], BOX_HALF[2]), yaw)
        d.mocap_pos[m.body("push_target").mocapid[0]] = (tx, ty, 0.0005)

    def box_pose(self, env: BimanualUR5eEnv) -> tuple[np.ndarray, np.ndarray]:
        b = env.data.body("push_box")
        return b.xpos.copy(), b.xmat.reshape(3, 3).copy()

    def target_pos(self, env: BimanualUR5eEnv) -> np.ndarray:
        return env.data.mocap_pos[env.model.body("push_target").mocapid[0]].copy()

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        p, r = self.box_pose(env)
        corners = (
            p[:2] + np.array([[sx * BOX_HALF[0], sy * BOX_HALF[1]] for sx in (-1, 1) for sy in (-1, 1)]) @ r[:2, :2].T
        )
        off = np.abs(corners - self.target_pos(env)[:2])
        return bool(np.all(off < TARGET_HALF))

    def debug(self, env: BimanualUR5eEnv) -> str:
        p, r = self.box_pose(env)
        yaw = np.degrees(np.arctan2(r[1, 0], r[0, 0]))
        return f"box {np.round(p, 3)} yaw {yaw:.1f} target {np.round(self.target_pos(env)[:2], 3)}"

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        """Closed grippers come down in front of the box's front face, then push it onto the target together."""
        c, r = self.box_pose(env)
        goal = self.target_pos(env)
        n = r[:, 0] * (1, 1, 0)
        n /= np.linalg.norm(n)  # outward normal of the front face
        rot = {a: grasp_frame(a) for a in ("left", "right")}
        contact = {}
        for a, sy in SIDES:
            p = c + r @ np.array([BOX_HALF[0], sy * PUSH_Y, 0])
            contact[a] = np.array([p[0], p[1], PUSH_Z]) + FINGER_OFFSET * n
        d = (goal - c) * (1, 1, 0)
        above = {a: contact[a] + 0.05 * n + (0, 0, 0.10) for a in contact}
        front = {a: contact[a] + 0.04 * n for a in contact}
        wp = lambda steps, pos: Waypoint(steps, (pos["left"], rot["left"]), (pos["right"], rot["right"]), 1.0, 1.0)
        # The push ends with both contacts where the front face of a box centred on the target (yaw 0)
        # would be: the lagging end catches up on the way, which squares the box as it arrives.
        end = {a: np.array([goal[0] + BOX_HALF[0] + FINGER_OFFSET, goal[1] + sy * PUSH_Y, PUSH_Z]) for a, sy in SIDES}
        steps = int(np.clip(np.linalg.norm(d) / 0.007, 15, 45))
        wps = [wp(25, above), wp(12, front), wp(6, contact), wp(steps, end)]
        return WaypointExpert(env, wps)
