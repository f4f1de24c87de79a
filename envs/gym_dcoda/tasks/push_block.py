"""Push Block (paper §IV, real-world task): both arms push a long foam block past the front of the workspace.

The paper's block is 0.07 x 0.35 x 0.12 m, placed anywhere in a 0.97 x 0.43 m region and
rotated by up to 13 degrees; a success is "the block is pushed past the front of the
workspace". Scaled to this table (the arms' bases are 1.5 m apart instead of the real rig's
~1 m, and the reachable strip between them is narrower), the block becomes 0.05 x 0.25 x
0.08 m with its long axis along y (between the arms, so each arm pushes one half of it),
its centre is spawned in a 0.16 x 0.12 m region behind the middle of the table, the yaw
range stays the paper's +-13 degrees, and "the front of the workspace" (+x, towards the
front camera) is the line x = ``FRONT_LINE``: the block's centre must cross it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert, frame_from_axes

HALF_SIZE = np.array([0.025, 0.125, 0.04])  # half extents: thin along x (push axis), long along y
MAX_YAW = np.deg2rad(13.0)
FRONT_LINE = 0.20  # world x of the front of the workspace; the block's centre must pass it
PUSH_Y = 0.075  # each pinch point pushes this far from the block's middle, along its long axis
PUSH_Z = 0.045  # commanded pinch height while pushing (the arms sag ~1.5 cm under load)
CLEARANCE = 0.015  # gap between the closed fingers and the block's back face before the push


def yaw_of(quat: np.ndarray) -> float:
    """Heading about world z of a body that only rotates about z (the block stays upright)."""
    w, x, y, z = quat
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class PushBlock(Task):
    name = "push_block"
    description = "Push the block to the front of the table with both arms."
    max_episode_steps = 120
    object_bodies = ("block",)
    spawn_low = np.array([-0.14, -0.06])
    spawn_high = np.array([0.02, 0.06])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        # Foam: light, with a moderate friction of its own (priority over the table's 1.0) so that
        # it slides instead of tipping over when pushed.
        spec.add_material(name="foam_block", rgba=(0.95, 0.75, 0.1, 1), specular=0.1, shininess=0.1)
        block = spec.worldbody.add_body(name="block", pos=(0, 0, HALF_SIZE[2]))
        block.add_freejoint(name="block_joint")
        block.add_geom(
            name="block",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=HALF_SIZE,
            mass=0.12,
            material="foam_block",
            friction=(0.4, 0.005, 0.0001),
            condim=4,
            priority=1,
        )
        # A dark stripe along the top marks the long axis so wrist views show the block's heading.
        spec.add_material(name="foam_stripe", rgba=(0.15, 0.15, 0.2, 1))
        block.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(0.006, HALF_SIZE[1] * 0.8, 0.001),
            pos=(0, 0, HALF_SIZE[2] + 0.001),
            material="foam_stripe",
            contype=0,
            conaffinity=0,
            mass=0,
        )
        # The front line of the workspace, painted on the table (visual only).
        spec.add_material(name="front_line", rgba=(0.85, 0.1, 0.1, 1))
        spec.worldbody.add_geom(
            name="front_line",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(0.004, 0.4, 0.0005),
            pos=(FRONT_LINE, 0, 0.0005),
            material="front_line",
            contype=0,
            conaffinity=0,
        )

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        xy = rng.uniform(self.spawn_low, self.spawn_high)
        yaw = rng.uniform(-MAX_YAW, MAX_YAW)
        env.place_free_body("block_joint", (xy[0], xy[1], HALF_SIZE[2]), yaw)

    def block_pose(self, env: BimanualUR5eEnv) -> tuple[np.ndarray, float]:
        """Centre (world) and yaw of the block."""
        body = env.data.body("block")
        return body.xpos.copy(), yaw_of(body.xquat)

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        c, _ = self.block_pose(env)
        return bool(c[0] > FRONT_LINE and c[2] < 2 * HALF_SIZE[2])  # pushed over the line, not lifted

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        c, yaw = self.block_pose(env)
        u = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # block's short axis (its push normal)
        v = np.array([-np.sin(yaw), np.cos(yaw), 0.0])  # block's long axis
        # Closed grippers point down, tilted 30 degrees towards each other: pointing straight
        # down, the far half of the block is at the edge of the UR5e's reach from its base.
        tilt = np.array([0.0, np.sin(np.pi / 6), -np.cos(np.pi / 6)])
        rot = {s: frame_from_axes(tilt * (1, -s, 1), v) for s in (-1, 1)}
        behind = HALF_SIZE[0] + 0.012 + CLEARANCE  # closed finger pads reach ~1.2 cm from the pinch axis
        contact = {s: c * (1, 1, 0) + s * PUSH_Y * v - behind * u for s in (-1, 1)}
        low = np.array([0, 0, PUSH_Z])
        high = np.array([0, 0, 2 * HALF_SIZE[2] + 0.08])
        # Both pushers move along the block's normal by the same distance: they touch the back
        # face together and keep pushing it squarely, past the front line by a few centimetres.
        dist = (FRONT_LINE + 0.05 - c[0]) / u[0] + CLEARANCE
        end = {s: contact[s] + dist * u + low for s in (-1, 1)}
        wps = [
            Waypoint(25, (contact[-1] + high, rot[-1]), (contact[1] + high, rot[1]), 1.0, 1.0),
            Waypoint(15, (contact[-1] + low, rot[-1]), (contact[1] + low, rot[1]), 1.0, 1.0),
            Waypoint(50, (end[-1], rot[-1]), (end[1], rot[1]), 1.0, 1.0),
            Waypoint(15, (end[-1] + (0, 0, 0.05), rot[-1]), (end[1] + (0, 0, 0.05), rot[1]), 1.0, 1.0),
        ]
        return WaypointExpert(env, wps)
