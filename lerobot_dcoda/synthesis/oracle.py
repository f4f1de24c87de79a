"""``oracle``: the true target views, re-rendered in the simulator (issue 4 item 4; the upper bound).

Why: it is the ground truth every other synthesizer is scored against (``benchmarks/nvs_quality.py``), and
the ceiling of what augmentation can give a policy. For a recorded frame it restores the physics state
(``sim.state``), puts each arm at its relabelled joints (IK of ``E' = C T C^-1 E``, paper Sec. III-D), and,
for a contact-rich frame whose two arms share one world translation Δ (paper Sec. III-C), moves the
jointly grasped object(s) by the same Δ so the grasp is preserved; then renders both wrist cameras of
that one scene (so the two target views are mutually consistent, as D-CODA's joint model must be).

It checks that each rendered camera really sits at ``C T`` (position < ``pos_tol`` m, 1e-4 by default,
and rotation < ``rot_tol`` rad): a relabelled joint vector that does not reach the sampled pose would make
the "ground truth" silently wrong.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ..robots.poses import pose_error
from .base import SimContext, SynthesisBatch, SynthesisResult, Synthesizer, SynthesizerConfig, register_synthesizer


class OracleError(RuntimeError):
    """The re-rendered camera does not land on ``C T`` (relabelled joints inconsistent with ``T``)."""


@dataclass
class OracleConfig(SynthesizerConfig):
    """Tolerances of the ``C T`` check."""

    pos_tol: float = 1e-4
    rot_tol: float = 1e-3
    # Also return the rendered target depth (metres) in ``SynthesisResult.depth``.
    render_depth: bool = True


def free_object_qpos(env: Any, objects: Sequence[str] | None = None) -> list[int]:
    """qpos addresses of the free joints of ``objects`` (default: the task's object bodies)."""
    m = env.model
    names = tuple(objects) if objects is not None else tuple(env.task.object_bodies)
    adr = []
    for name in names:
        body = m.body(name).id
        for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body]):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                adr.append(int(m.jnt_qposadr[j]))
    return adr


def set_perturbed_state(env: Any, ctx: SimContext, i: int, obj_adr: Sequence[int]) -> None:
    """Put the env in sample ``i``'s perturbed scene: recorded state, relabelled arms, shifted objects."""
    env.set_sim_state(ctx.sim_state[i])
    if ctx.joints is not None:
        for a, q in ctx.joints.items():
            env.data.qpos[env.arm_qpos_adr[a]] = q[i]
    if ctx.object_shift is not None and np.any(ctx.object_shift[i]):
        for adr in obj_adr:
            env.data.qpos[adr : adr + 3] += ctx.object_shift[i]
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)


def _body_poses(env: Any) -> np.ndarray:
    out = np.tile(np.eye(4), (env.model.nbody, 1, 1))
    out[:, :3, :3] = env.data.xmat.reshape(-1, 3, 3)
    out[:, :3, 3] = env.data.xpos
    return out


def sim_part_motion(ctx: SimContext, arms: Sequence[str]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Exact kinematic scene motion of a simulator batch, for :func:`~.warp.warp_view`'s moving parts.

    Labels are MuJoCo body ids from the segmentation of each source view (0, the world body, for the
    static scene); each body's world motion ``M_b = X_b' X_b^-1`` compares the recorded state with the
    perturbed one (relabelled joints of BOTH arms, shifted grasped objects): known to the augmentation
    before any image is made, no target render involved. Returned in each arm's source camera frame,
    ``A_b = C^-1 M_b C``.
    """
    from .masks import render_segmentation

    env = ctx.env
    obj_adr = free_object_qpos(env, ctx.objects)
    saved = env.sim_state()
    labels: dict[str, list[np.ndarray]] = {a: [] for a in arms}
    motions: dict[str, list[np.ndarray]] = {a: [] for a in arms}
    try:
        for i in range(len(ctx.sim_state)):
            env.set_sim_state(ctx.sim_state[i])
            before = _body_poses(env)
            cams = {a: env.camera_pose(ctx.camera(a)) for a in arms}
            segs = {a: render_segmentation(env, ctx.camera(a)) for a in arms}
            set_perturbed_state(env, ctx, i, obj_adr)
            world = _body_poses(env) @ np.linalg.inv(before)
            world[0] = np.eye(4)
            for a in arms:
                labels[a].append(segs[a])
                motions[a].append(np.linalg.inv(cams[a])[None] @ world @ cams[a][None])
    finally:
        env.set_sim_state(saved)
    return {a: np.stack(v) for a, v in labels.items()}, {a: np.stack(v) for a, v in motions.items()}


@register_synthesizer("oracle", OracleConfig)
class OracleSynthesizer(Synthesizer):
    """Re-renders both wrist views at the perturbed poses from the recorded simulator state."""

    needs_sim = True
    config: OracleConfig

    def _synthesize(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult:
        ctx = batch.sim
        assert ctx is not None  # checked by Synthesizer.check
        env = ctx.env
        arms = batch.arms
        n = batch.batch_size
        for arm in arms:
            size = env._size(ctx.camera(arm))
            if batch.images[arm].shape[1:3] != (size, size):
                raise ValueError(
                    f"the simulator renders {ctx.camera(arm)} at {size}x{size}, the batch's {arm} images are "
                    f"{batch.images[arm].shape[1:3]}: make the env with wrist_size matching the dataset"
                )
        obj_adr = free_object_qpos(env, ctx.objects)
        saved = env.sim_state()
        images = {a: [] for a in arms}
        depth = {a: [] for a in arms}
        pos_err = {a: np.zeros(n) for a in arms}
        rot_err = {a: np.zeros(n) for a in arms}
        try:
            for i in range(n):
                env.set_sim_state(ctx.sim_state[i])
                src = {
                    a: ctx.source_camera_pose[a][i]
                    if ctx.source_camera_pose is not None
                    else env.camera_pose(ctx.camera(a))
                    for a in arms
                }
                set_perturbed_state(env, ctx, i, obj_adr)
                for a in arms:
                    cam = ctx.camera(a)
                    want = src[a] @ batch.perturbations[a][i]
                    pe, re = pose_error(env.camera_pose(cam), want)
                    pos_err[a][i], rot_err[a][i] = float(pe), float(re)
                    if pe > self.config.pos_tol or re > self.config.rot_tol:
                        raise OracleError(
                            f"sample {i}, {a} arm: the camera at the relabelled joints is {pe:.2e} m / {re:.2e} rad "
                            f"from C T (tolerance {self.config.pos_tol:g} m / {self.config.rot_tol:g} rad); the "
                            "joints in SimContext.joints do not realise the perturbation (wrong rows or IK result?)"
                        )
                    if self.config.render_depth:
                        rgb, d = env.render_rgbd(cam)
                        depth[a].append(d[..., 0])
                    else:
                        rgb = env.render_camera(cam)
                    images[a].append(rgb)
        finally:
            env.set_sim_state(saved)
        return SynthesisResult(
            images={a: np.stack(v) for a, v in images.items()},
            valid={a: np.ones((n, *batch.images[a].shape[1:3]), bool) for a in arms},
            depth={a: np.stack(v) for a, v in depth.items()} if self.config.render_depth else None,
            info={
                "camera_pos_err": {a: float(pos_err[a].max()) for a in arms},
                "camera_rot_err": {a: float(rot_err[a].max()) for a in arms},
            },
        )


def sim_context_from_relabel(
    env: Any,
    relabel: Any,
    rows: Sequence[int] | np.ndarray,
    sim_state: np.ndarray,
    profile: Any,
) -> SimContext:
    """The :class:`SimContext` of episode ``rows`` after :func:`~lerobot_dcoda.perturb.relabel.relabel_episode`.

    ``relabel``: the episode's ``RelabelResult``; ``sim_state``: the episode's recorded ``sim.state``
    ``(N, D)``; ``profile``: the ``RobotProfile`` (joint indices per arm). Contact-rich rows get their
    shared world translation Δ as ``object_shift`` (the perturbation's ``world_translation``, else the
    camera displacement, which equals Δ for a pure translation).
    """
    rows = np.asarray(rows, dtype=int)
    joints = {arm.name: relabel.state[rows][:, arm.state_indices] for arm in profile.arms}
    shift = np.zeros((len(rows), 3))
    first = profile.arms[0].name
    for k, t in enumerate(rows):
        if not (relabel.contact[t] and relabel.augmented[t]):
            continue
        p = relabel.perturbations.get(int(t))
        if p is not None and p.world_translation is not None:
            shift[k] = p.world_translation
        else:
            shift[k] = relabel.camera_pose[first][t][:3, 3] - relabel.source_camera_pose[first][t][:3, 3]
    return SimContext(
        env=env,
        sim_state=np.asarray(sim_state, np.float64)[rows],
        joints=joints,
        object_shift=shift,
        source_camera_pose={a: relabel.source_camera_pose[a][rows] for a in joints},
    )
