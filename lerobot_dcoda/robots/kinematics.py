"""Batched forward and inverse kinematics of a bimanual rig described by a :class:`RobotProfile`.

Why here and batched: D-CODA needs every frame's wrist-camera pose ``C`` and end-effector pose ``E``
(paper Sec. III-D, ``E' = C T C^-1 E``) and, for every augmented frame, joint targets that reach ``E'``
by inverse kinematics; the contact-rich sampler (Sec. III-C) calls IK inside its cost function, so IK
must be cheap for many targets at once. FK and Jacobians come from pytorch-kinematics (one serial
chain per arm, float64); the solver is a damped least-squares / Levenberg-Marquardt loop written here
so that it can (a) start from the frame's own joints, (b) respect joint limits, (c) cap each step so
it stays on the seed's IK branch, and (d) return the equivalent solution nearest the seed (angles
wrapped by 2 pi), so neighbouring frames never flip elbow or wrist.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytorch_kinematics as pk
import torch
from numpy.typing import ArrayLike, NDArray

from .poses import Array, as_pose, inverse, pose_error
from .profile import ArmProfile, ProfileError, RobotProfile, load_profile

# pytorch-kinematics 0.10 keys its MJCF joint map by mjtJoint enums; MuJoCo >= 3.12 hands it ints.
pk.mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk.mjcf.JOINT_TYPE_MAP.items()}

FRAMES = ("flange", "end_effector", "camera")
# Torch intra-op threads used inside FK/IK. The tensors here are small (batches of 4x4 and 6x6), so
# threads buy nothing, and on a busy 2-core machine OpenMP's spin-waiting made batched IK 10-50x
# slower than single-threaded (measured: 840 targets in 0.04 s vs 0.4-3.5 s with 2 threads).
TORCH_THREADS = 1


@contextlib.contextmanager
def torch_threads(n: int = TORCH_THREADS) -> Iterator[None]:
    """Temporarily run torch with ``n`` intra-op threads (restored afterwards; ~30 us per use)."""
    old = torch.get_num_threads()
    if old == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


class StateError(ValueError):
    """``observation.state`` does not fit the robot profile (wrong dimension, NaN, ...)."""


@dataclass
class IKConfig:
    """Damped least-squares IK settings (defaults measured on the UR5e rig, see benchmarks/kinematics.py)."""

    max_iters: int = 40
    # Stop iterating once both errors are below these (m, rad).
    stop_pos: float = 1e-6
    stop_rot: float = 1e-6
    # A solution counts as valid below these errors (m, rad): the 1 mm / 0.01 rad.
    accept_pos: float = 1e-3
    accept_rot: float = 1e-2
    # Initial LM damping (m^2 scale); adapted per target (x0.3 after a good step, x10 after a bad one).
    damping: float = 1e-4
    # Largest joint-space step per iteration (rad): keeps the solver on the seed's IK branch.
    max_step: float = 0.25
    # A solution further than this from the seed in any joint (rad, after wrapping) is rejected as a
    # branch change (elbow/wrist flip); None disables the check.
    max_joint_change: float | None = math.pi / 2
    # Extra attempts from the seed plus Gaussian noise (rad) for targets the first attempt missed.
    restarts: int = 2
    restart_noise: float = 0.15
    seed: int = 0


@dataclass
class IKResult:
    """Per-target outcome; ``q`` is the seed where ``success`` is False (never a half-solved pose)."""

    q: Array
    success: NDArray[np.bool_]
    pos_err: Array
    rot_err: Array
    iterations: int = 0
    reason: list[str] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return float(self.success.mean()) if self.success.size else 1.0


def _strip_mjcf(path: Path) -> str:
    """MJCF text with meshes, textures and lights removed: kinematics needs none, and pytorch-kinematics
    parses from a string where relative asset paths would not resolve."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(path))
    for g in list(spec.geoms):
        if g.type in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_HFIELD, mujoco.mjtGeom.mjGEOM_SDF):
            spec.delete(g)
    for group in (spec.meshes, spec.textures, spec.hfields, spec.skins, spec.lights, spec.materials):
        for item in list(group):
            spec.delete(item)
    return spec.to_xml()


@functools.lru_cache(maxsize=16)
def load_serial_chain(path: str, root: str, tip: str) -> pk.SerialChain:
    """One arm's chain from ``root`` to ``tip`` (float64, CPU), parsed once per process."""
    p = Path(path)
    try:
        if p.suffix.lower() == ".urdf":
            chain = pk.build_serial_chain_from_urdf(p.read_bytes(), tip, root)
        else:
            full = pk.build_chain_from_mjcf(_strip_mjcf(p), body=root)
            chain = pk.SerialChain(full, tip, root)
    except (KeyError, ValueError) as e:
        raise ProfileError(
            f"cannot build a kinematic chain from {p} between root {root!r} and flange {tip!r}: {e}. Check "
            "'root_link' and 'flange_frame' in the profile (MJCF: body/site names; URDF: link names)"
        ) from e
    return chain.to(dtype=torch.float64)


def _rotvec(rot: torch.Tensor) -> torch.Tensor:
    """log map of ``(..., 3, 3)`` rotations, robust near 0 and pi (via a sign-normalised quaternion)."""
    q = pk.matrix_to_quaternion(rot)
    q = torch.where(q[..., :1] < 0, -q, q)
    return pk.quaternion_to_axis_angle(q)


def _skew(v: torch.Tensor) -> torch.Tensor:
    z = torch.zeros_like(v[..., 0])
    return torch.stack(
        [
            torch.stack([z, -v[..., 2], v[..., 1]], -1),
            torch.stack([v[..., 2], z, -v[..., 0]], -1),
            torch.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


class ArmKinematics:
    """FK / IK of one arm in world coordinates; joint vectors are in the profile's ``joint_names`` order."""

    def __init__(self, arm: ArmProfile, model_path: Path) -> None:
        self.arm = arm
        self.chain = load_serial_chain(str(model_path), arm.root_link, arm.flange_frame)
        names = self.chain.get_joint_parameter_names()
        missing = [j for j in arm.joint_names if j not in names]
        extra = [j for j in names if j not in arm.joint_names]
        if missing or extra:
            raise ProfileError(
                f"arm {arm.name!r}: the chain {arm.root_link!r} -> {arm.flange_frame!r} in {model_path} has joints "
                f"{names}; the profile's joint_names are {arm.joint_names} (missing from the model: {missing}, "
                f"model joints not in the profile: {extra}). List exactly the chain's joints in dataset order."
            )
        # chain joint k is profile joint perm[k]
        self.perm = [arm.joint_names.index(j) for j in names]
        self.inv_perm = [names.index(j) for j in arm.joint_names]
        self.n = len(names)
        if arm.joint_limits is not None:
            lim = np.asarray(arm.joint_limits, dtype=np.float64)
            lo, hi = lim[:, 0], lim[:, 1]
        else:
            lo_c, hi_c = (np.asarray(x, dtype=np.float64) for x in self.chain.get_joint_limits())
            lo, hi = lo_c[self.inv_perm], hi_c[self.inv_perm]
        self.lower, self.upper = lo, hi
        self.base = as_pose(arm.base_pose, f"{arm.name} base_pose")
        self.base_inv = inverse(self.base)
        self.offsets = {
            "flange": np.eye(4),
            "end_effector": as_pose(arm.end_effector_offset),
            "camera": as_pose(arm.wrist_camera.mount),
        }
        self._t_lo = torch.as_tensor(lo[self.inv_perm])
        self._t_hi = torch.as_tensor(hi[self.inv_perm])

    # ---------------------------------------------------------------- FK
    def _fk_local(self, q_chain: torch.Tensor) -> torch.Tensor:
        return self.chain.forward_kinematics_tensor(q_chain)[self.chain._serial_eef_frame_idx]

    def flange_poses(self, q: ArrayLike) -> Array:
        """Flange-to-world poses ``(N, 4, 4)`` for joint vectors ``(N, n)``."""
        qc = torch.as_tensor(np.asarray(q, dtype=np.float64)[:, self.perm])
        with torch.no_grad(), torch_threads():
            local = self._fk_local(qc).numpy()
        return self.base @ local

    def poses(self, q: ArrayLike, frames: tuple[str, ...] = FRAMES) -> dict[str, Array]:
        """World poses of the flange, the end effector and the wrist camera (OpenCV axes)."""
        flange = self.flange_poses(q)
        return {f: flange @ self.offsets[f] for f in frames}

    def jacobian(self, q: ArrayLike, frame: str = "end_effector") -> Array:
        """World-frame geometric Jacobian ``(N, 6, n)`` of ``frame`` (rows: linear then angular velocity),
        columns in the profile's joint order."""
        qc = torch.as_tensor(np.asarray(q, dtype=np.float64).reshape(-1, self.n)[:, self.perm])
        with torch.no_grad(), torch_threads():
            j, _ = self._jac_and_pose(qc, torch.as_tensor(self.offsets[frame]))
        j = j.numpy()[:, :, self.inv_perm]
        r = self.base[:3, :3]
        return np.concatenate([r @ j[:, :3], r @ j[:, 3:]], axis=1)

    # ---------------------------------------------------------------- IK
    def _jac_and_pose(self, qc: torch.Tensor, tool: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Base-frame geometric Jacobian and pose of ``flange @ tool``."""
        j, t_f = self.chain.jacobian_tensor(qc, ret_eef_pose=True)
        t_tool = t_f @ tool
        dp = t_tool[:, :3, 3] - t_f[:, :3, 3]
        jv = j[:, :3] - _skew(dp) @ j[:, 3:]
        return torch.cat([jv, j[:, 3:]], 1), t_tool

    @staticmethod
    def _err(target: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        ep = target[:, :3, 3] - pose[:, :3, 3]
        er = _rotvec(target[:, :3, :3] @ pose[:, :3, :3].transpose(1, 2))
        return torch.cat([ep, er], 1)

    def _solve(self, target: torch.Tensor, seed: torch.Tensor, tool: torch.Tensor, cfg: IKConfig) -> tuple:
        n_t = len(target)
        q = seed.clone()
        lam = torch.full((n_t,), cfg.damping, dtype=torch.float64)
        j, pose = self._jac_and_pose(q, tool)
        err = self._err(target, pose)
        cost = (err**2).sum(1)
        eye = torch.eye(self.n, dtype=torch.float64)
        iters = 0
        for iters in range(1, cfg.max_iters + 1):  # noqa: B007
            active = (err[:, :3].norm(dim=1) > cfg.stop_pos) | (err[:, 3:].norm(dim=1) > cfg.stop_rot)
            idx = active.nonzero()[:, 0]
            if len(idx) == 0:
                break
            ja, ea, la = j[idx], err[idx], lam[idx]
            jt = ja.transpose(1, 2)
            h = jt @ ja + la[:, None, None] * eye
            dq = torch.linalg.solve(h, (jt @ ea[:, :, None]))[:, :, 0]
            scale = torch.clamp(cfg.max_step / (dq.abs().amax(1) + 1e-12), max=1.0)
            q_new = torch.minimum(torch.maximum(q[idx] + dq * scale[:, None], self._t_lo), self._t_hi)
            j_new, pose_new = self._jac_and_pose(q_new, tool[idx] if tool.dim() == 3 else tool)
            e_new = self._err(target[idx], pose_new)
            c_new = (e_new**2).sum(1)
            better = c_new < cost[idx]
            acc = idx[better]
            q[acc], j[acc], err[acc], cost[acc] = q_new[better], j_new[better], e_new[better], c_new[better]
            lam[idx] = torch.where(better, torch.clamp(la * 0.3, min=1e-10), torch.clamp(la * 10.0, max=1e3))
        return q, err, iters

    def ik(
        self,
        target: ArrayLike,
        seed: ArrayLike,
        frame: str = "end_effector",
        config: IKConfig | None = None,
    ) -> IKResult:
        """Joint vectors placing ``frame`` at the world poses ``target`` ``(N, 4, 4)``, seeded by ``seed`` ``(N, n)``.

        Unreachable or out-of-limit targets are reported (``success`` False, ``reason``) and keep the
        seed; they never raise.
        """
        cfg = config or IKConfig()
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        tgt = as_pose(target, "IK target").reshape(-1, 4, 4)
        seed_np = np.asarray(seed, dtype=np.float64).reshape(len(tgt), self.n)
        if not np.all(np.isfinite(seed_np)):
            raise StateError("IK seed contains NaN or inf; seed IK from the frame's own (finite) joints")
        seed_np = np.clip(seed_np, self.lower, self.upper)
        local = torch.as_tensor(self.base_inv @ tgt)
        tool = torch.as_tensor(self.offsets[frame])
        seed_c = torch.as_tensor(seed_np[:, self.perm])
        best_q = seed_c.clone()
        best_ok = torch.zeros(len(tgt), dtype=torch.bool)
        rng = np.random.default_rng(cfg.seed)
        todo = torch.arange(len(tgt))
        total_iters = 0
        for attempt in range(cfg.restarts + 1):
            if len(todo) == 0:
                break
            start = seed_c[todo]
            if attempt > 0:
                noise = torch.as_tensor(rng.normal(0.0, cfg.restart_noise, tuple(start.shape)))
                start = torch.minimum(torch.maximum(start + noise, self._t_lo), self._t_hi)
            with torch.no_grad(), torch_threads():
                q, err, it = self._solve(local[todo], start, tool, cfg)
            total_iters += it
            q = self._nearest(q, seed_c[todo])
            ok = (err[:, :3].norm(dim=1) < cfg.accept_pos) & (err[:, 3:].norm(dim=1) < cfg.accept_rot)
            if cfg.max_joint_change is not None:
                ok &= (q - seed_c[todo]).abs().amax(1) <= cfg.max_joint_change
            best_q[todo[ok]] = q[ok]
            best_ok[todo[ok]] = True
            todo = todo[~ok]
        q_out = best_q.numpy()[:, self.inv_perm]
        q_out = np.where(best_ok.numpy()[:, None], q_out, np.asarray(seed, dtype=np.float64).reshape(q_out.shape))
        reached = self.poses(q_out, (frame,))[frame]
        pos_err, rot_err = pose_error(reached, tgt)
        success = best_ok.numpy()
        reasons = ["" if s else "no IK solution within limits near the seed" for s in success]
        return IKResult(q_out, success, pos_err, rot_err, total_iters, reasons)

    def _nearest(self, q: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        """Replace each angle by its 2 pi-equivalent closest to the seed, where the joint limits allow."""
        wrapped = seed + torch.remainder(q - seed + math.pi, 2 * math.pi) - math.pi
        inside = (wrapped >= self._t_lo) & (wrapped <= self._t_hi)
        return torch.where(inside, wrapped, q)


class BimanualKinematics:
    """FK/IK for all arms of a profile, reading joints straight from ``observation.state`` rows."""

    def __init__(self, profile: RobotProfile | str | Path) -> None:
        self.profile = profile if isinstance(profile, RobotProfile) else load_profile(profile)
        self.arms = {a.name: ArmKinematics(a, self.profile.resolve_model_path(a)) for a in self.profile.arms}

    def check_state(self, state: ArrayLike) -> Array:
        """``state`` as float64 ``(N, state_dim)``; wrong dimension or NaN raise :class:`StateError`."""
        s = np.asarray(state, dtype=np.float64)
        if s.ndim == 1:
            s = s[None]
        if s.ndim != 2 or s.shape[1] != self.profile.state_dim:
            raise StateError(
                f"observation.state has shape {tuple(np.shape(state))}, but robot profile {self.profile.name!r} "
                f"expects (..., {self.profile.state_dim}) with joints at {self._index_summary()}. The dataset is "
                "missing joints or was recorded with another robot: choose the matching profile or fix "
                "'state_dim' / 'state_indices' in the profile file."
            )
        bad = ~np.isfinite(s).all(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            raise StateError(
                f"observation.state has NaN/inf in {len(rows)} frame(s) (first: {rows[:5].tolist()}); FK of such a "
                "frame is undefined. Drop or repair those frames before augmenting."
            )
        return s

    def _index_summary(self) -> str:
        return ", ".join(f"{a.name}={a.state_indices}" for a in self.profile.arms)

    def arm_joints(self, state: ArrayLike) -> dict[str, Array]:
        s = self.check_state(state)
        return {a.name: s[:, a.state_indices] for a in self.profile.arms}

    def poses(self, state: ArrayLike, frames: tuple[str, ...] = FRAMES) -> dict[str, dict[str, Array]]:
        """``{arm: {frame: (N, 4, 4)}}`` world poses of flange, end effector and wrist camera."""
        return {name: self.arms[name].poses(q, frames) for name, q in self.arm_joints(state).items()}

    def camera_poses(self, state: ArrayLike) -> dict[str, Array]:
        """Wrist-camera-to-world poses (OpenCV axes) per arm: the ``C`` of paper Sec. III-D."""
        return {k: v["camera"] for k, v in self.poses(state, ("camera",)).items()}

    def end_effector_poses(self, state: ArrayLike) -> dict[str, Array]:
        """End-effector-to-world poses per arm: the ``E`` of paper Sec. III-D."""
        return {k: v["end_effector"] for k, v in self.poses(state, ("end_effector",)).items()}

    def ik(
        self,
        targets: dict[str, ArrayLike],
        state: ArrayLike,
        frame: str = "end_effector",
        config: IKConfig | None = None,
    ) -> dict[str, IKResult]:
        """Per-arm IK for world ``targets`` ``{arm: (N, 4, 4)}``, each seeded from its frame's own joints."""
        joints = self.arm_joints(state)
        unknown = set(targets) - set(joints)
        if unknown:
            raise ValueError(f"targets for unknown arm(s) {sorted(unknown)}; arms: {list(joints)}")
        return {arm: self.arms[arm].ik(t, joints[arm], frame, config) for arm, t in targets.items()}
