"""Where an arm's links are in space: their collision capsules, posed by forward kinematics.

Why: under D-CODA each arm's camera moves by its own perturbation, and the arm's joints are relabelled by
IK, so the OTHER arm, seen in one arm's wrist view, moves too. Reprojecting that view as a static scene
leaves the other arm where it was (on held-out lift-ball pairs the other arm caused ~2/3 of the static
warp's squared error). The simulator can segment the other arm exactly; a real RGB-D dataset cannot, but
its robot model can: a scene point within a few millimetres of one of the other arm's link capsules
belongs to that link, and the link's motion follows from FK of the recorded and the relabelled joints.

The model is the arm's own kinematic model file (the profile's MJCF, or a URDF MuJoCo can load): its
capsule / cylinder / sphere geoms (the collision geometry every Menagerie arm has) are the link shapes,
posed with MuJoCo's kinematics of that same file. What hangs off the flange (the gripper, not part of the
arm's model) is one more capsule along the flange's z axis whose end cap reaches the end effector (the
fingertips) and no further: a cap reaching past them would take the table under a pressing gripper for
gripper (on dual push buttons that cost up to 6.7 dB on a training pair).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .poses import as_pose, inverse
from .profile import ArmProfile, ProfileError

# MuJoCo geom types used as link shapes (capsules; cylinders and spheres are close enough for a margin test).
_SPHERE, _CAPSULE, _CYLINDER = 2, 3, 5


@dataclass(frozen=True)
class LinkShapes:
    """Capsules in world coordinates, per frame: centres ``(N, G, 3)``, axes ``(N, G, 3)`` (unit),
    half-lengths and radii ``(G,)``, and which posed body ``(G,)`` each belongs to (index into ``bodies``)."""

    centres: np.ndarray
    axes: np.ndarray
    half_lengths: np.ndarray
    radii: np.ndarray
    body: np.ndarray

    def take(self, i: int) -> LinkShapes:
        """Frame ``i`` alone (``N = 1``)."""
        return LinkShapes(self.centres[i : i + 1], self.axes[i : i + 1], self.half_lengths, self.radii, self.body)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of ``points`` ``(N, P, 3)`` to the surface of every capsule: ``(N, P, G)`` (negative inside)."""
        rel = points[:, :, None, :] - self.centres[:, None]  # (N, P, G, 3)
        along = np.einsum("npgk,ngk->npg", rel, self.axes)
        along = np.clip(along, -self.half_lengths, self.half_lengths)
        closest = self.centres[:, None] + along[..., None] * self.axes[:, None]
        return np.linalg.norm(points[:, :, None, :] - closest, axis=-1) - self.radii


@functools.lru_cache(maxsize=8)
def _load(path: str) -> object:
    import mujoco

    from .kinematics import _strip_mjcf

    p = Path(path)
    if p.suffix.lower() == ".urdf":
        return mujoco.MjModel.from_xml_path(str(p))
    return mujoco.MjModel.from_xml_string(_strip_mjcf(p))


class ArmGeometry:
    """One arm's link capsules and body poses in world coordinates for joint vectors in profile order."""

    def __init__(self, arm: ArmProfile, model_path: Path, tool_radius: float = 0.045) -> None:
        import mujoco

        self.arm = arm
        self.model = _load(str(model_path))
        m = self.model
        try:
            self.qpos_adr = [int(m.jnt_qposadr[m.joint(j).id]) for j in arm.joint_names]  # type: ignore[attr-defined]
            root = m.body(arm.root_link).id  # type: ignore[attr-defined]
        except KeyError as e:
            raise ProfileError(
                f"arm {arm.name!r}: {model_path} has no joint/body {e}; the link geometry needs the profile's "
                "joint_names and root_link to name the model's joints and root body"
            ) from e
        self._data = mujoco.MjData(m)
        self._root = root
        try:  # the flange is a site (MJCF) or a body (a URDF link)
            self._flange = ("site", int(m.site(arm.flange_frame).id))  # type: ignore[attr-defined]
        except KeyError:
            self._flange = ("body", int(m.body(arm.flange_frame).id))  # type: ignore[attr-defined]
        # the bodies downstream of the root that a joint moves (everything of the arm but its fixed base)
        moving = [b for b in range(m.nbody) if self._moves(b)]  # type: ignore[attr-defined]
        self.bodies = moving
        geoms = [
            g
            for g in range(m.ngeom)
            if int(m.geom_bodyid[g]) in moving and m.geom_type[g] in (_SPHERE, _CAPSULE, _CYLINDER)
        ]  # type: ignore[attr-defined]  # noqa: E501
        if not geoms:
            raise ProfileError(
                f"arm {arm.name!r}: {model_path} has no capsule, cylinder or sphere geoms on its moving links, "
                "so the other arm cannot be located in a wrist view; add collision capsules to the model or turn "
                "scene motion off (--scene-motion none)"
            )
        self._geoms = np.array(geoms)
        size = m.geom_size[self._geoms]  # type: ignore[attr-defined]
        gtype = m.geom_type[self._geoms]  # type: ignore[attr-defined]
        self._radius = size[:, 0].astype(np.float64)
        self._half = np.where(gtype == _SPHERE, 0.0, size[:, 1]).astype(np.float64)
        self._geom_body = np.array([moving.index(int(m.geom_bodyid[g])) for g in geoms])  # type: ignore[attr-defined]
        self.base = as_pose(arm.base_pose, f"{arm.name} base_pose")
        self.tool_length = float(as_pose(arm.end_effector_offset)[2, 3])
        self.tool_radius = float(min(tool_radius, 0.5 * self.tool_length))

    def _moves(self, b: int) -> bool:
        m = self.model
        while b > 0:
            if m.body_jntnum[b] > 0:  # type: ignore[attr-defined]
                return True
            b = int(m.body_parentid[b])  # type: ignore[attr-defined]
        return False

    def _kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per frame: body poses ``(nb, 4, 4)``, geom poses ``(G, 4, 4)`` and the flange pose, all in world."""
        import mujoco

        m, d = self.model, self._data
        d.qpos[:] = 0.0
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        root = np.eye(4)
        root[:3, :3], root[:3, 3] = d.xmat[self._root].reshape(3, 3), d.xpos[self._root]
        to_world = self.base @ inverse(root)

        def pose(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
            p = np.tile(np.eye(4), (len(pos), 1, 1))
            p[:, :3, :3], p[:, :3, 3] = rot.reshape(-1, 3, 3), pos
            return to_world @ p

        bodies = pose(d.xmat[self.bodies], d.xpos[self.bodies])
        geoms = pose(d.geom_xmat[self._geoms], d.geom_xpos[self._geoms])
        kind, idx = self._flange
        if kind == "site":
            flange = pose(d.site_xmat[[idx]], d.site_xpos[[idx]])[0]
        else:
            flange = pose(d.xmat[[idx]], d.xpos[[idx]])[0]
        return bodies, geoms, flange

    def posed(self, q: np.ndarray) -> tuple[np.ndarray, LinkShapes]:
        """At joints ``q`` ``(N, n)``, one kinematics pass per frame: the world poses ``(N, nb + 1, 4, 4)`` of the
        moving bodies then the tool (the flange frame), and the link capsules (the tool's has body index ``nb``)."""
        q = np.atleast_2d(np.asarray(q, np.float64))
        poses, centres, axes = [], [], []
        seg = self.tool_length - self.tool_radius  # the tool segment; its end cap ends at the end effector
        for row in q:
            bodies, geoms, flange = self._kinematics(row)
            poses.append(np.concatenate([bodies, flange[None]]))
            z = flange[:3, 2]
            centres.append(np.concatenate([geoms[:, :3, 3], (flange[:3, 3] + 0.5 * seg * z)[None]]))
            axes.append(np.concatenate([geoms[:, :3, 2], z[None]]))
        shapes = LinkShapes(
            centres=np.stack(centres),
            axes=np.stack(axes),
            half_lengths=np.append(self._half, 0.5 * seg),
            radii=np.append(self._radius, self.tool_radius),
            body=np.append(self._geom_body, len(self.bodies)),
        )
        return np.stack(poses), shapes

    def body_poses(self, q: np.ndarray) -> np.ndarray:
        """World poses ``(N, nb + 1, 4, 4)`` of the moving bodies, then the tool (the flange frame)."""
        return self.posed(q)[0]
