"""Coordinated Lift Ball (paper §IV-A): squeeze a large ball between both grippers and lift it.

Scaled to this table: the paper's 0.65 x 0.91 m PerAct2 region becomes 0.24 x 0.16 m in
front of both arms, and "above 0.95 m" (table at ~0.75 m in RLBench) becomes the ball
centre 0.20 m above the table top.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert, frame_from_axes

RADIUS = 0.07
SUCCESS_Z = 0.20


class CoordinatedLiftBall(Task):
    name = "coordinated_lift_ball"
    description = "Lift the ball with both arms."
    max_episode_steps = 110
    object_bodies = ("ball",)
    spawn_low = np.array([-0.12, -0.08])
    spawn_high = np.array([0.12, 0.08])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="ball", rgba=(0.85, 0.2, 0.15, 1))
        ball = spec.worldbody.add_body(name="ball", pos=(0, 0, RADIUS))
        ball.add_freejoint(name="ball_joint")
        ball.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=(RADIUS, 0, 0),
            mass=0.15,
            material="ball",
            friction=(1.5, 0.02, 0.001),
            condim=4,
        )

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        xy = rng.uniform(self.spawn_low, self.spawn_high)
        env.place_free_body("ball_joint", (xy[0], xy[1], RADIUS))

    def ball_pos(self, env: BimanualUR5eEnv) -> np.ndarray:
        return env.data.body("ball").xpos.copy()

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        return bool(self.ball_pos(env)[2] > SUCCESS_Z)

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        c = self.ball_pos(env)
        # Grippers horizontal, facing each other along y, as in the home pose (wrist camera on
        # top); both open fingertips of each gripper press the ball at its equator.
        rot_l = frame_from_axes((0, 1, 0), (-1, 0, 0))
        rot_r = frame_from_axes((0, -1, 0), (1, 0, 0))
        z = RADIUS
        side = lambda d: ((c + (0, -d, 0)) * (1, 1, 0) + (0, 0, z), (c + (0, d, 0)) * (1, 1, 0) + (0, 0, z))  # noqa: E731
        pre_l, pre_r = side(RADIUS + 0.10)
        touch_l, touch_r = side(RADIUS - 0.02)
        up = np.array([0, 0, 0.22])
        wps = [
            Waypoint(30, (pre_l + (0, 0, 0.05), rot_l), (pre_r + (0, 0, 0.05), rot_r), 0.0, 0.0),
            Waypoint(15, (pre_l, rot_l), (pre_r, rot_r), 0.0, 0.0),
            Waypoint(20, (touch_l, rot_l), (touch_r, rot_r), 0.0, 0.0),
            Waypoint(30, (touch_l + up, rot_l), (touch_r + up, rot_r), 0.0, 0.0),
        ]
        return WaypointExpert(env, wps)
