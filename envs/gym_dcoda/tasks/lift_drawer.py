"""Lift Drawer (paper §IV, real-world task): squeeze a square drawer between both grippers and lift it.

The paper's drawer is 0.29 x 0.29 x 0.15 m, placed anywhere in a 0.48 x 0.38 m region and
rotated by up to 25 degrees; a success is "the drawer is lifted to a height above 0.22 m".
Scaled to this scene (a 2F-85 opens 85 mm, the arms stand 1.5 m apart), the drawer is an
open-top 0.16 x 0.16 x 0.08 m box, spawned in a 0.20 x 0.12 m region in the middle of the
table with the paper's +-25 degree yaw range, and the success height scales with the drawer
(0.22 m * 0.08 / 0.15 ~ 0.12 m): its centre must rise 0.12 m above its resting height.
Both grippers must squeeze it from two opposite sides: nothing else can hold it up.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert, frame_from_axes

HALF_SIZE = np.array([0.08, 0.08, 0.04])  # outer half extents of the drawer
WALL = 0.008  # wall and bottom thickness
MAX_YAW = np.deg2rad(25.0)
LIFT = 0.12  # success: centre this far above its resting height
GRASP_Z = 0.055  # pinch height while squeezing: just above the middle of the side walls
PITCH = np.deg2rad(20.0)  # grippers point this much downwards, so their housings clear the table
SQUEEZE = 0.015  # how far the commanded pinch point goes inside the side wall (sets the grip force)
FINGER_REACH = 0.005  # the open fingertips stick out this far beyond the pinch point


def yaw_of(quat: np.ndarray) -> float:
    """Heading about world z of a body that only rotates about z."""
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def side_frame(approach: np.ndarray, opening: np.ndarray) -> np.ndarray:
    """Gripper frame with horizontal fingers, flipped so that the wrist camera sits above the gripper.

    The wrist camera is offset along the 2F-85 frame's -x (= -(y x z)): with the fingers
    opening horizontally, one of the two opening directions would put it under the table.
    """
    rot = frame_from_axes(approach, opening)
    return rot if rot[2, 0] < 0 else frame_from_axes(approach, -np.asarray(opening, float))


class LiftDrawer(Task):
    name = "lift_drawer"
    description = "Lift the drawer with both arms."
    max_episode_steps = 110
    object_bodies = ("drawer",)
    spawn_low = np.array([-0.10, -0.06])
    spawn_high = np.array([0.10, 0.06])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="drawer", rgba=(0.2, 0.45, 0.75, 1), specular=0.2, shininess=0.3)
        spec.add_material(name="drawer_inside", rgba=(0.55, 0.7, 0.85, 1))
        spec.add_material(name="drawer_handle", rgba=(0.9, 0.9, 0.92, 1), specular=0.6, shininess=0.8)
        drawer = spec.worldbody.add_body(name="drawer", pos=(0, 0, HALF_SIZE[2]))
        drawer.add_freejoint(name="drawer_joint")
        hx, hy, hz = HALF_SIZE
        t = WALL / 2
        box = mujoco.mjtGeom.mjGEOM_BOX
        # Open-top box: bottom plate and four walls. Grip friction is high (rubber pads on
        # painted wood); the walls are rigid enough for the squeeze not to need compliance.
        parts = [
            ((0, 0, -hz + t), (hx, hy, t), "drawer_inside"),
            ((hx - t, 0, t), (t, hy, hz - t), "drawer"),
            ((-hx + t, 0, t), (t, hy, hz - t), "drawer"),
            ((0, hy - t, t), (hx - WALL, t, hz - t), "drawer"),
            ((0, -hy + t, t), (hx - WALL, t, hz - t), "drawer"),
        ]
        for pos, size, mat in parts:
            drawer.add_geom(
                type=box, pos=pos, size=size, material=mat, density=400, friction=(1.2, 0.01, 0.001), condim=4
            )
        # A handle on the front (+x) panel: visual only, it tells the wrist cameras which side is which.
        drawer.add_geom(
            type=box,
            pos=(hx + 0.006, 0, 0.005),
            size=(0.006, 0.03, 0.006),
            material="drawer_handle",
            contype=0,
            conaffinity=0,
            mass=0,
        )

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        xy = rng.uniform(self.spawn_low, self.spawn_high)
        yaw = rng.uniform(-MAX_YAW, MAX_YAW)
        env.place_free_body("drawer_joint", (xy[0], xy[1], HALF_SIZE[2]), yaw)

    def drawer_pose(self, env: BimanualUR5eEnv) -> tuple[np.ndarray, float]:
        body = env.data.body("drawer")
        return body.xpos.copy(), yaw_of(body.xquat)

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        return bool(self.drawer_pose(env)[0][2] > HALF_SIZE[2] + LIFT)

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        c, yaw = self.drawer_pose(env)
        u = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # drawer's front axis (handle side)
        v = np.array([-np.sin(yaw), np.cos(yaw), 0.0])  # squeeze axis: the side walls face the arms
        # The left arm (at -y) squeezes the -v wall, the right arm the +v wall; open fingers
        # lie horizontally so that both fingertips press the wall and resist the drawer tipping.
        rot = {s: side_frame(-s * np.cos(PITCH) * v - (0, 0, np.sin(PITCH)), u) for s in (-1, 1)}
        base = c * (1, 1, 0) + (0, 0, GRASP_Z)
        at = lambda s, d: base + s * (HALF_SIZE[1] + FINGER_REACH + d) * v  # noqa: E731
        up = np.array([0, 0, LIFT + 0.06])
        hover = np.array([0, 0, 0.06])
        wps = [
            Waypoint(30, (at(-1, 0.10) + hover, rot[-1]), (at(1, 0.10) + hover, rot[1]), 0.0, 0.0),
            Waypoint(15, (at(-1, 0.10), rot[-1]), (at(1, 0.10), rot[1]), 0.0, 0.0),
            Waypoint(20, (at(-1, -SQUEEZE), rot[-1]), (at(1, -SQUEEZE), rot[1]), 0.0, 0.0),
            Waypoint(30, (at(-1, -SQUEEZE) + up, rot[-1]), (at(1, -SQUEEZE) + up, rot[1]), 0.0, 0.0),
        ]
        return WaypointExpert(env, wps)
