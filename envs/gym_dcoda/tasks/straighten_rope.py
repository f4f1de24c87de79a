"""Bimanual Straighten Rope (paper §IV-A, from PerAct2): pull both ends of a bent rope into their target areas.

The paper spawns "a long rope and target areas" in PerAct2's 0.65 x 0.91 m workspace, and a
success is "when both ends of a rope are in their target areas". Scaled to this table, a
0.48 m rope is spawned in a random bent shape (a random mix of a C and an S curve) with its
middle in a 0.16 x 0.08 m region and its chord within 25 degrees of the arms' axis, and the
two 9 x 9 cm target areas, 0.42 m apart along y (shorter than the rope, so that reaching both
means the rope is nearly straight), are spawned with their midpoint in a 0.20 x 0.06 m region.
Each end and its target area share a colour: the left arm takes the blue end to the blue
area, the right arm the green end to the green area. An end counts as inside its area when
it lies over the patch on the table (within 4 cm of the table top).

The rope is a chain of 16 capsule links joined by damped hinge pairs (no self-collision)
rather than a ``composite`` cable: a plain chain is stable at the scene's 2 ms step without
the elasticity plugin, and it is cheap enough that rendering, not physics, stays the bulk of
a step (the rope costs ~10% more per rendered step than lift ball on CPU rendering).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..base_env import BimanualUR5eEnv, Task
from ..experts import Waypoint, WaypointExpert, frame_from_axes
from ..scene import add_target_area

N_LINKS = 16
LINK = 0.03  # link length; the rope is N_LINKS * LINK = 0.48 m long
RADIUS = 0.014
LENGTH = N_LINKS * LINK
TARGET_HALF = (0.045, 0.045)
TARGET_GAP = 0.42  # distance between the two target centres
END_MAX_Z = 0.04  # an end lifted higher than this is not "in" the area
MAX_CHORD_YAW = np.deg2rad(25.0)
GRASP_Z = 0.02  # pinch height when grasping: mid-window (0.014-0.026 m works); pads straddle the equator
CARRY_Z = 0.07
# Light links spinning fast make the chain's velocity terms blow up under the semi-implicit
# integrator: every dof, the root's included, gets damping and (reflected) rotor inertia.
DAMPING = 0.005
ARMATURE = 2e-4
COLORS = {"left": (0.15, 0.35, 0.95, 1), "right": (0.1, 0.75, 0.25, 1)}


def _angle_between(r1: np.ndarray, r2: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(r1.T @ r2) - 1) / 2, -1, 1)))


class GravityCompensatedExpert(WaypointExpert):
    """A :class:`WaypointExpert` whose joint targets cancel the arms' steady-state sag.

    The UR5e joints are position servos (torque = kp * (target - q) - kd * qdot) with no
    gravity compensation, so a low, outstretched arm settles 1-2 cm below its target, by an
    amount that depends on the pose. Grasping a 28 mm rope lying on the table leaves a window
    of about 1 cm for the pinch height (lower, the finger pads jam on the table and tilt and
    squeeze the rope out upwards; higher, they close above its equator), which that sag
    would eat. Adding gravity torque / kp at the IK solution to each joint target makes the
    servo settle on the IK solution itself. Only the emitted action changes: the IK warm
    start and the interpolation are the plain expert's.
    """

    def __init__(self, env: BimanualUR5eEnv, waypoints: list[Waypoint]) -> None:
        super().__init__(env, waypoints)
        m = env.model
        self._scratch = mujoco.MjData(m)
        self._kp = {a: m.actuator_gainprm[env.arm_act[a], 0].copy() for a in ("left", "right")}

    def act(self) -> np.ndarray:
        action = super().act()
        env, d = self.env, self._scratch
        d.qpos[:] = env.data.qpos
        for a in ("left", "right"):
            d.qpos[env.arm_qpos_adr[a]] = self.q[a]
        d.qvel[:] = 0.0
        mujoco.mj_forward(env.model, d)
        for i, a in enumerate(("left", "right")):
            action[7 * i : 7 * i + 6] += d.qfrc_bias[env.arm_dof_adr[a]] / self._kp[a]
        return action


class BimanualStraightenRope(Task):
    name = "bimanual_straighten_rope"
    description = "Pull both ends of the rope into their target areas."
    max_episode_steps = 130
    object_bodies = tuple(f"rope_{i}" for i in range(N_LINKS))
    rope_low = np.array([-0.08, -0.04])
    rope_high = np.array([0.08, 0.04])
    target_low = np.array([-0.10, -0.03])
    target_high = np.array([0.10, 0.03])

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        spec.add_material(name="rope", rgba=(0.92, 0.45, 0.1, 1))
        for arm, rgba in COLORS.items():
            spec.add_material(name=f"rope_end_{arm}", rgba=rgba)
            add_target_area(spec, f"target_{arm}", TARGET_HALF, (*rgba[:3], 0.8))
        parent = spec.worldbody
        for i in range(N_LINKS):
            body = parent.add_body(name=f"rope_{i}", pos=(0, 0, RADIUS) if i == 0 else (LINK, 0, 0))
            if i == 0:
                root = body.add_freejoint(name="rope_joint")
                root.armature, root.damping = ARMATURE, (DAMPING, 0, 0)
            else:
                # Two hinges (bend in the table plane, bend out of it) and no twist: a third of
                # the chain's dofs saved, and twist does not matter for a rope dragged by its ends.
                for axis, tag in (((0, 0, 1), "yaw"), ((0, 1, 0), "pitch")):
                    body.add_joint(
                        name=f"rope_{tag}_{i}",
                        type=mujoco.mjtJoint.mjJNT_HINGE,
                        axis=axis,
                        damping=DAMPING,
                        armature=ARMATURE,
                    )
            mat = "rope_end_left" if i == 0 else "rope_end_right" if i == N_LINKS - 1 else "rope"
            # What collides is one sphere per inner link (one contact with the table instead of a
            # capsule's two: contacts are most of the step time) and a capsule for the two end
            # links, whose line contact with the finger pads keeps a grasped end from pivoting
            # in the grip. The cameras see capsules. contype 2 / conaffinity 1: links touch the
            # table and the grippers but not each other (cheap, and no jitter between neighbours).
            end_link = i in (0, N_LINKS - 1)
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=(0, 0, 0, LINK, 0, 0),
                size=(RADIUS, 0, 0),
                material=mat,
                density=400,
                friction=(1.2, 0.005, 0.0001),
                contype=2 if end_link else 0,
                conaffinity=1 if end_link else 0,
            )
            if not end_link:
                body.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    pos=(LINK / 2, 0, 0),
                    size=(RADIUS, 0, 0),
                    mass=0,
                    friction=(1.2, 0.005, 0.0001),
                    contype=2,
                    conaffinity=1,
                    group=3,
                )
            parent = body
        spec.body("rope_0").add_site(name="rope_end_left", pos=(0, 0, 0), size=(0.005, 0, 0))
        parent.add_site(name="rope_end_right", pos=(LINK, 0, 0), size=(0.005, 0, 0))

    # ------------------------------------------------------------------ reset
    @staticmethod
    def _random_shape(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Link headings of a random bent rope, and its link start points (first at the origin).

        Bends are a C component (constant curvature) plus an S component (a sine), rejected
        until the rope is clearly bent but its ends still point away from each other, so
        that each end stays on its own arm's side of the table.
        """
        while True:
            c = rng.uniform(-1.0, 1.0) * np.pi * 0.9
            s = rng.uniform(-1.0, 1.0) * np.pi * 0.8
            k = np.arange(N_LINKS - 1) / (N_LINKS - 2)
            bends = (c + s * np.pi / 2 * np.sin(2 * np.pi * k + rng.uniform(-0.3, 0.3))) / (N_LINKS - 1)
            heading = np.r_[0.0, np.cumsum(bends)]
            pts = np.vstack([[0.0, 0.0], np.cumsum(LINK * np.c_[np.cos(heading), np.sin(heading)], 0)])
            chord = pts[-1] - pts[0]
            dist = float(np.linalg.norm(chord))
            if not 0.45 * LENGTH < dist < 0.85 * LENGTH:
                continue
            cdir = chord / dist
            ends_ok = (
                np.cos(heading[0] - np.arctan2(cdir[1], cdir[0])) > 0.0
                and np.cos(heading[-1] - np.arctan2(cdir[1], cdir[0])) > 0.0
            )
            if ends_ok:
                return heading, pts

    def sample_layout(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, dict[str, np.ndarray]]:
        """Link headings, rope start point, yaw of the first link, and the two target centres.

        Targets lie anywhere in their region except where an end already lies in (or next to)
        its area, so that every episode starts with both ends to be moved; a rope placement for
        which no such targets exist (both ends hugging their areas' y band) is drawn again.
        """
        while True:
            heading, pts = self._random_shape(rng)
            chord = pts[-1] - pts[0]
            # Rotate the chord onto +y (left end at -y), then by a random yaw, and centre the rope.
            rot = np.pi / 2 - np.arctan2(chord[1], chord[0]) + rng.uniform(-MAX_CHORD_YAW, MAX_CHORD_YAW)
            c, s = np.cos(rot), np.sin(rot)
            pts = pts @ np.array([[c, s], [-s, c]]) - pts.mean(0) @ np.array([[c, s], [-s, c]])
            pts = pts + rng.uniform(self.rope_low, self.rope_high)
            ends = {"left": pts[0], "right": pts[-1]}
            for _ in range(20):
                centre = rng.uniform(self.target_low, self.target_high)
                tgt = {a: centre + (0, sgn * TARGET_GAP / 2) for a, sgn in (("left", -1), ("right", 1))}
                if all(np.any(np.abs(ends[a] - tgt[a]) > np.asarray(TARGET_HALF) + 0.02) for a in tgt):
                    return heading, pts[0], heading[0] + rot, tgt

    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        heading, start, h0, tgt = self.sample_layout(rng)
        m, d = env.model, env.data
        env.place_free_body("rope_joint", (start[0], start[1], RADIUS), h0)
        for i in range(1, N_LINKS):
            d.qpos[m.jnt_qposadr[m.joint(f"rope_yaw_{i}").id]] = heading[i] - heading[i - 1]
            d.qpos[m.jnt_qposadr[m.joint(f"rope_pitch_{i}").id]] = 0.0
        for arm, xy in tgt.items():
            d.mocap_pos[m.body(f"target_{arm}").mocapid[0]] = (*xy, 0.0005)

    # ------------------------------------------------------------------ state
    def end_pos(self, env: BimanualUR5eEnv, arm: str) -> np.ndarray:
        return env.data.site(f"rope_end_{arm}").xpos.copy()

    def target_pos(self, env: BimanualUR5eEnv, arm: str) -> np.ndarray:
        return env.data.mocap_pos[env.model.body(f"target_{arm}").mocapid[0]].copy()

    def end_in_target(self, env: BimanualUR5eEnv, arm: str) -> bool:
        e, t = self.end_pos(env, arm), self.target_pos(env, arm)
        return bool(np.all(np.abs(e[:2] - t[:2]) < TARGET_HALF) and e[2] < END_MAX_Z)

    def is_success(self, env: BimanualUR5eEnv) -> bool:
        return self.end_in_target(env, "left") and self.end_in_target(env, "right")

    # ------------------------------------------------------------------ expert
    def make_expert(self, env: BimanualUR5eEnv) -> WaypointExpert:
        d = env.data
        grasp, rot, tip_offset = {}, {}, {}
        for arm, link, inward in (("left", 0, 1.0), ("right", N_LINKS - 1, -1.0)):
            body = d.body(f"rope_{link}")
            axis = body.xmat.reshape(3, 3)[:, 0] * (1, 1, 0)
            axis /= np.linalg.norm(axis)
            grasp[arm] = body.xpos * (1, 1, 0) + axis * LINK / 2  # middle of the end link
            tangent = inward * axis  # from the end into the rope
            tip_offset[arm] = self.end_pos(env, arm) * (1, 1, 0) - grasp[arm]
            # Point down, fingers closing across the rope; of the two such frames take the one
            # nearer the current gripper orientation (the smaller wrist turn).
            opening = np.cross((0, 0, 1), tangent)
            cur = d.site_xmat[env.pinch_site[arm]].reshape(3, 3)
            cands = [frame_from_axes((0, 0, -1), sgn * opening) for sgn in (1, -1)]
            rot[arm] = min(cands, key=lambda r: _angle_between(r, cur))
        # Carry each grasp point so that the end (held rigidly in the grip) lands on its target.
        place = {a: self.target_pos(env, a) * (1, 1, 0) - tip_offset[a] for a in ("left", "right")}
        z = lambda h: np.array([0, 0, h])  # noqa: E731
        L, R = "left", "right"
        wps = [
            Waypoint(25, (grasp[L] + z(0.12), rot[L]), (grasp[R] + z(0.12), rot[R]), 0.0, 0.0),
            Waypoint(15, (grasp[L] + z(GRASP_Z), rot[L]), (grasp[R] + z(GRASP_Z), rot[R]), 0.0, 0.0),
            Waypoint(8, (grasp[L] + z(GRASP_Z), rot[L]), (grasp[R] + z(GRASP_Z), rot[R]), 1.0, 1.0),
            Waypoint(10, (grasp[L] + z(CARRY_Z), rot[L]), (grasp[R] + z(CARRY_Z), rot[R]), 1.0, 1.0),
            Waypoint(30, (place[L] + z(CARRY_Z), rot[L]), (place[R] + z(CARRY_Z), rot[R]), 1.0, 1.0),
            Waypoint(10, (place[L] + z(GRASP_Z), rot[L]), (place[R] + z(GRASP_Z), rot[R]), 1.0, 1.0),
            Waypoint(8, (place[L] + z(GRASP_Z), rot[L]), (place[R] + z(GRASP_Z), rot[R]), 0.0, 0.0),
            Waypoint(10, (place[L] + z(0.12), rot[L]), (place[R] + z(0.12), rot[R]), 0.0, 0.0),
        ]
        return GravityCompensatedExpert(env, wps)
