"""Coordinated Lift Tray (paper §IV-A, "Coordinated Lift Tray Easy"): both arms lift a tray carrying an item.

The paper spawns the tray in a 0.46 x 0.64 m region, 70% (per side) of PerAct2's 0.65 x 0.91 m
workspace, without rotation, and counts a success when tray and item are both above 1.2 m. Scaled
to this table: 70% of the lift-ball region (0.24 x 0.16 m) gives 0.168 x 0.112 m, and "lifted"
becomes both bodies at least 0.15 m above their rest height with the item still on the tray
(an item that slid off and was caught by a finger does not count).

The tray has a round handle bar beyond each of its +-y ends, like PerAct2's tray handles: each
gripper comes down on one bar from outside and above, closes around it and lifts. The bars run
along x, so the grasp does not depend on how far the gripper is tilted about x; the tray's centre
of mass hangs below the line through both grasps, which keeps it level while it is carried.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert, frame_from_axes

PLATE_HALF = (0.07, 0.11, 0.005)  # tray floor (x, y, z half extents)
RIM_HALF_H = 0.0125  # rim walls stand on the floor
RIM_T = 0.004
HANDLE_Y = 0.165  # handle bar axis, from the tray centre
HANDLE_Z = 0.04
HANDLE_R = 0.008
HANDLE_HALF_LEN = 0.045
ITEM_HALF = 0.02
LIFT_SUCCESS = 0.15  # above the rest height, for tray and item
GRIP_TILT_DEG = 30.0  # tilt of the downward approach towards the table centre: keeps the wrists reachable and apart


def grasp_frame(arm: str, tilt_deg: float = GRIP_TILT_DEG) -> np.ndarray:
    """Gripper pointing down, tilted about x towards the other arm, fingers opening (mostly) along y.

    Why tilted: pointing straight down, a UR5e standing 0.75 m away cannot bring its pinch point
    within ~0.1 m of the table's centre line; 30 degrees reaches the whole task region and keeps the
    two wrists apart. Both wrist cameras then sit on the front (+x) side of their gripper. Shared by
    the tasks whose grippers work from above (lift tray, push box, push buttons).
    """
    t = np.radians(tilt_deg)
    s = 1.0 if arm == "left" else -1.0
    return frame_from_axes((0, s * np.sin(t), -np.cos(t)), (0, np.cos(t), s * np.sin(t)))


class CoordinatedLiftTray(Task):
    """Grasp both handles of a tray carrying a small box and lift it level with both arms."""

    name = "coordinated_lift_tray"
    description = "Lift the tray with the item on it using both arms."
    max_episode_steps = 100
    object_bodies = ("tray", "tray_item")
    spawn_low = np.array([-0.084, -0.056])
    spawn_high = np.array([0.084, 0.056])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="tray", rgba=(0.15, 0.45, 0.75, 1))
        spec.add_material(name="tray_handle", rgba=(0.1, 0.1, 0.12, 1))
        spec.add_material(name="tray_item", rgba=(0.95, 0.65, 0.1, 1))
        box = mujoco.mjtGeom.mjGEOM_BOX
        fr = (1.2, 0.02, 0.001)
        tray = spec.worldbody.add_body(name="tray", pos=(0, 0, 0))
        tray.add_freejoint(name="tray_joint")
        px, py, pz = PLATE_HALF
        tray.add_geom(type=box, size=PLATE_HALF, pos=(0, 0, pz), mass=0.15, material="tray", friction=fr)
        wall_z = 2 * pz + RIM_HALF_H
        for sx in (-1, 1):
            tray.add_geom(
                type=box, size=(RIM_T, py, RIM_HALF_H), pos=(sx * (px - RIM_T), 0, wall_z), mass=0.02, material="tray"
            )
        for sy in (-1, 1):
            tray.add_geom(
                type=box, size=(px, RIM_T, RIM_HALF_H), pos=(0, sy * (py - RIM_T), wall_z), mass=0.02, material="tray"
            )
            # two short arms carry the bar out beyond the end wall, leaving room for the inner finger
            arm_half = (HANDLE_Y - py) / 2
            for sx in (-1, 1):
                tray.add_geom(
                    type=box,
                    size=(0.005, arm_half, 0.005),
                    pos=(sx * (HANDLE_HALF_LEN - 0.005), sy * (py + arm_half), HANDLE_Z),
                    mass=0.005,
                    material="tray_handle",
                )
            tray.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                size=(HANDLE_R, HANDLE_HALF_LEN, 0),
                pos=(0, sy * HANDLE_Y, HANDLE_Z),
                quat=(np.sqrt(0.5), 0, np.sqrt(0.5), 0),
                mass=0.01,
                material="tray_handle",
                friction=(1.5, 0.02, 0.002),
                condim=4,
            )
        item = spec.worldbody.add_body(name="tray_item", pos=(0, 0, 2 * pz + ITEM_HALF))
        item.add_freejoint(name="tray_item_joint")
        item.add_geom(type=box, size=(ITEM_HALF,) * 3, mass=0.05, material="tray_item", friction=fr)

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        xy = rng.uniform(self.spawn_low, self.spawn_high)
        env.place_free_body("tray_joint", (xy[0], xy[1], 0.0))
        env.place_free_body("tray_item_joint", (xy[0], xy[1], 2 * PLATE_HALF[2] + ITEM_HALF))

    def tray_pose(self, env: BimanualUR5eEnv) -> tuple[np.ndarray, np.ndarray]:
        b = env.data.body("tray")
        return b.xpos.copy(), b.xmat.reshape(3, 3).copy()

    def item_pos(self, env: BimanualUR5eEnv) -> np.ndarray:
        return env.data.body("tray_item").xpos.copy()

    def item_on_tray(self, env: BimanualUR5eEnv) -> bool:
        """The item rests inside the tray's footprint, just above its floor (not hanging off a finger)."""
        p, r = self.tray_pose(env)
        local = r.T @ (self.item_pos(env) - p)
        inside = abs(local[0]) < PLATE_HALF[0] and abs(local[1]) < PLATE_HALF[1]
        return bool(inside and 0.0 < local[2] < 2 * PLATE_HALF[2] + 2.5 * ITEM_HALF)

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        rest_item = 2 * PLATE_HALF[2] + ITEM_HALF
        return bool(
            self.tray_pose(env)[0][2] > LIFT_SUCCESS
            and self.item_pos(env)[2] > rest_item + LIFT_SUCCESS
            and self.item_on_tray(env)
        )

    def debug(self, env: BimanualUR5eEnv) -> str:
        return f"tray {np.round(self.tray_pose(env)[0], 3)} item {np.round(self.item_pos(env), 3)}"

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        """Open grippers come down on the handle bars along their axis, close, and lift together (tray level)."""
        p, r = self.tray_pose(env)
        rot = {a: grasp_frame(a) for a in ("left", "right")}
        bar = {a: p + r @ np.array([0, (-1 if a == "left" else 1) * HANDLE_Y, HANDLE_Z]) for a in ("left", "right")}
        # approach along the gripper axis, from above and outside the tray
        pre = {a: bar[a] - 0.08 * rot[a][:, 2] for a in bar}
        up = np.array([0, 0, 0.22])
        wps = [
            Waypoint(25, (pre["left"], rot["left"]), (pre["right"], rot["right"]), 0.0, 0.0),
            Waypoint(15, (bar["left"], rot["left"]), (bar["right"], rot["right"]), 0.0, 0.0),
            Waypoint(8, (bar["left"], rot["left"]), (bar["right"], rot["right"]), 1.0, 1.0),
            Waypoint(40, (bar["left"] + up, rot["left"]), (bar["right"] + up, rot["right"]), 1.0, 1.0),
        ]
        return WaypointExpert(env, wps)
