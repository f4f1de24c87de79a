"""Dual Push Buttons (paper §IV-A): press two specified buttons at the same time, one with each arm.

The paper spawns three buttons of different colours in PerAct2's 0.65 x 0.91 m workspace and counts
a success when the two specified buttons are pressed simultaneously. PerAct2 names the pair in the
language goal, but the policy trained here (ACT) gets no language, so the pair is fixed: the left arm
presses the red button and the right arm the blue one; the green button is a distractor (pressing it
neither helps nor fails the episode).

Scaled to this table: the buttons are spawned uniformly in 0.24 x 0.36 m around the table centre
(the lift-ball region, widened along y because each button must be reached by one arm), at least
9 cm apart, with red at least 14 cm to the left (-y) of blue so that the arms never cross.

A button is a coloured cap on a spring-loaded slide joint (preloaded against its upper stop) in a
dark housing; "pressed" is the cap pushed down by more than half of its 12 mm travel.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert
from .lift_tray import grasp_frame

COLOURS = {"red": (0.9, 0.1, 0.1, 1), "green": (0.1, 0.8, 0.2, 1), "blue": (0.1, 0.3, 0.95, 1)}
HOUSING_R, HOUSING_HALF_H = 0.03, 0.01
CAP_R, CAP_HALF_H = 0.02, 0.008
CAP_BASE_Z = 2 * HOUSING_HALF_H + 0.001  # cap body origin, above the housing top
CAP_TOP_Z = CAP_BASE_Z + 2 * CAP_HALF_H  # cap top at rest, above the table
TRAVEL = 0.012
PRESSED = 0.5 * TRAVEL
MIN_GAP = 0.09  # between button centres
MIN_RED_BLUE_DY = 0.14  # red left of blue: each arm presses the button on its own side
# The tilted, closed fingertips reach ~2 cm below the pinch point: the expert stops the pinch point
# TOUCH_Z above the resting cap top (fingertips ~1 cm clear of it), then pushes it down to PRESS_Z,
# i.e. ~1 cm of cap travel (the arm's gravity sag adds a few mm; the stop is at 12 mm).
TOUCH_Z = 0.032
PRESS_Z = 0.011


class DualPushButtons(Task):
    """Press the red button with the left arm and the blue one with the right arm at the same time."""

    name = "dual_push_buttons"
    description = "Press the red button with the left arm and the blue button with the right arm at the same time."
    max_episode_steps = 70
    object_bodies = tuple(f"button_{c}{part}" for c in COLOURS for part in ("", "_cap"))
    spawn_low = np.array([-0.12, -0.18])
    spawn_high = np.array([0.12, 0.18])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="button_housing", rgba=(0.15, 0.15, 0.17, 1))
        cyl = mujoco.mjtGeom.mjGEOM_CYLINDER
        for c, rgba in COLOURS.items():
            spec.add_material(name=f"button_{c}", rgba=rgba)
            # mocap housing: reset moves it, nothing can push it
            housing = spec.worldbody.add_body(name=f"button_{c}", mocap=True, pos=(0, 0, 0.0005))
            housing.add_geom(
                type=cyl, size=(HOUSING_R, HOUSING_HALF_H, 0), pos=(0, 0, HOUSING_HALF_H), material="button_housing"
            )
            # a thin coloured ring on the housing, so the colour also shows while a finger covers the cap
            housing.add_geom(
                type=cyl,
                size=(HOUSING_R + 0.002, 0.002, 0),
                pos=(0, 0, HOUSING_HALF_H),
                material=f"button_{c}",
                contype=0,
                conaffinity=0,
            )
            cap = housing.add_body(name=f"button_{c}_cap", pos=(0, 0, CAP_BASE_Z))
            cap.add_joint(
                name=f"button_{c}_press",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=(0, 0, 1),
                range=(-TRAVEL, 0.0),
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                stiffness=300.0,
                springref=0.004,
                damping=3.0,
                solref_limit=(0.004, 1.0),
            )
            cap.add_geom(
                type=cyl,
                size=(CAP_R, CAP_HALF_H, 0),
                pos=(0, 0, CAP_HALF_H),
                mass=0.02,
                material=f"button_{c}",
                friction=(1.0, 0.01, 0.001),
            )

    def sample_layout(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Button centres by rejection sampling (deterministic given the generator)."""
        for _ in range(10_000):
            xy = rng.uniform(self.spawn_low, self.spawn_high, size=(3, 2))
            gaps = [np.linalg.norm(xy[i] - xy[j]) for i, j in ((0, 1), (0, 2), (1, 2))]
            if min(gaps) >= MIN_GAP and xy[2, 1] - xy[0, 1] >= MIN_RED_BLUE_DY:
                return dict(zip(COLOURS, xy, strict=True))
        raise RuntimeError("could not place the buttons")  # practically unreachable (~20% acceptance)

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        for c, xy in self.sample_layout(rng).items():
            env.data.mocap_pos[env.model.body(f"button_{c}").mocapid[0]] = (xy[0], xy[1], 0.0005)

    def button_pos(self, env: BimanualUR5eEnv, colour: str) -> np.ndarray:
        return env.data.mocap_pos[env.model.body(f"button_{colour}").mocapid[0]].copy()

    def depression(self, env: BimanualUR5eEnv, colour: str) -> float:
        """How far the cap is pushed down (m), 0 at rest."""
        return float(-env.data.joint(f"button_{colour}_press").qpos[0])

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        return self.depression(env, "red") > PRESSED and self.depression(env, "blue") > PRESSED

    def debug(self, env: BimanualUR5eEnv) -> str:
        return " ".join(f"{c} {1000 * self.depression(env, c):.1f}mm" for c in COLOURS)

    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        """Closed grippers hover over red (left) and blue (right), press both in the same segment, hold, rise."""
        rot = {a: grasp_frame(a) for a in ("left", "right")}
        top = {a: self.button_pos(env, c) + (0, 0, CAP_TOP_Z) for a, c in (("left", "red"), ("right", "blue"))}
        above = {a: top[a] + (0, 0, 0.07) for a in top}
        touch = {a: top[a] + (0, 0, TOUCH_Z) for a in top}
        press = {a: top[a] + (0, 0, PRESS_Z) for a in top}
        wp = lambda steps, pos: Waypoint(steps, (pos["left"], rot["left"]), (pos["right"], rot["right"]), 1.0, 1.0)
        return WaypointExpert(env, [wp(25, above), wp(12, touch), wp(10, press), wp(10, press), wp(10, above)])
