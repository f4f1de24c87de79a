"""The bimanual UR5e gymnasium environment; tasks are small subclasses of :class:`Task`.

One env owns the MuJoCo model, the renderers and the spaces (as gymnasium's
``MujocoEnv`` does); a :class:`Task` contributes objects, a reset distribution, a success
predicate and a scripted expert. Actions are 14 absolute joint-position targets (6 joints
and a gripper command in [0 open, 1 closed] per arm, left arm first).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar

import cv2
import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from . import gl, rig
from .scene import build_scene

CAMERAS = ("left_wrist", "right_wrist", "front")
# Names the definition of the contact ground truth (``step_contact``, recorded as ``sim.contact``). Change it
# whenever that definition changes: benchmarks/contacts.py keys its recording cache by it, so data recorded
# under an older definition is never scored against a newer one. "step": contact at any physics substep of
# the control step (before: "instant", the contacts after the step).
CONTACT_TRUTH = "step"
_MJ_CAMERA = {"left_wrist": "left/wrist_camera", "right_wrist": "right/wrist_camera", "front": "front"}
# mjSTATE_FULLPHYSICS alone leaves out mocap bodies (target areas, button housings): add them, so a
# stored state re-renders the frame. Same size as before for tasks without mocap bodies.
_SIM_STATE = (
    mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
)


@dataclass
class RenderConfig:
    """Image sizes of the three cameras; the wrist size is the one D-CODA augments.

    ``front_size=0`` leaves the front camera out of the observations: a wrist-camera policy never reads it,
    and rendering the whole scene from the front costs more than both wrist views together (~25 vs 2x11 ms
    per step on the 2-core CPU), so evaluation without it is ~40% faster.
    """

    wrist_size: int = 128
    front_size: int = 128
    # Render the wrist RGB at this size and area-downscale it to ``wrist_size`` (0: render at wrist_size).
    # For a policy trained on a dataset recorded large and downscaled (a small policy, a large synthesis
    # model): MuJoCo's native small render is not that image (measured 26-29 dB PSNR between a 64 px render
    # and a 128 px one downscaled), so evaluating on native renders would test the policy off its data.
    wrist_render_size: int = 0

    def __post_init__(self) -> None:
        if self.wrist_size <= 0 or self.front_size < 0:
            raise ValueError(
                f"wrist_size must be > 0 and front_size >= 0 (0 = no front camera); got {self.wrist_size}, "
                f"{self.front_size}"
            )
        if self.wrist_render_size and self.wrist_render_size < self.wrist_size:
            raise ValueError(
                f"wrist_render_size ({self.wrist_render_size}) must be 0 or >= wrist_size ({self.wrist_size}): "
                "it renders large and downscales"
            )


class Task(abc.ABC):
    """What differs between tasks: objects, reset distribution, success, expert."""

    name: ClassVar[str]
    description: ClassVar[str]
    max_episode_steps: ClassVar[int] = 150
    # Bodies whose contact with a gripper counts as "contact-rich" ground truth.
    object_bodies: ClassVar[tuple[str, ...]] = ()

    @abc.abstractmethod
    def add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the task's bodies to the scene before it is compiled."""

    @abc.abstractmethod
    def reset_objects(self, env: BimanualUR5eEnv, rng: np.random.Generator) -> None:
        """Place objects (qpos / mocap) for a new episode."""

    @abc.abstractmethod
    def is_success(self, env: BimanualUR5eEnv) -> bool: ...

    @abc.abstractmethod
    def make_expert(self, env: BimanualUR5eEnv):
        """A scripted expert with ``act(env) -> action`` for the current episode."""


class BimanualUR5eEnv(gym.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}
    control_hz: ClassVar[int] = 10

    def __init__(
        self,
        task: Task,
        render_mode: str | None = "rgb_array",
        wrist_size: int = 128,
        front_size: int = 128,
        depth: bool = False,
        render_images: bool = True,
        wrist_render_size: int = 0,
    ) -> None:
        self.task = task
        self.render_mode = render_mode
        self.render_cfg = RenderConfig(wrist_size, front_size, wrist_render_size)
        if depth and wrist_render_size:
            raise ValueError("wrist_render_size downscales RGB observations only: record depth at wrist_size")
        self.depth = depth
        # Experts benchmarks and physics-only tests need no pixels: skipping them is ~10x faster.
        self.render_images = render_images
        spec = build_scene()
        task.add_objects(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.n_substeps = round(1.0 / (self.control_hz * self.model.opt.timestep))
        self.task_description = task.description

        m = self.model
        self.arm_qpos_adr = {
            a: np.array([m.jnt_qposadr[m.joint(f"{a}/{j}_joint").id] for j in rig.JOINT_NAMES]) for a in rig.ARMS
        }
        self.arm_dof_adr = {
            a: np.array([m.jnt_dofadr[m.joint(f"{a}/{j}_joint").id] for j in rig.JOINT_NAMES]) for a in rig.ARMS
        }
        self.driver_qpos_adr = {a: m.jnt_qposadr[m.joint(f"{a}/gripper_right_driver_joint").id] for a in rig.ARMS}
        self.arm_act = {a: np.array([m.actuator(f"{a}/{j}").id for j in rig.JOINT_NAMES]) for a in rig.ARMS}
        self.grip_act = {a: m.actuator(f"{a}/gripper_fingers_actuator").id for a in rig.ARMS}
        self.pinch_site = {a: m.site(f"{a}/gripper_pinch").id for a in rig.ARMS}
        self.flange_site = {a: m.site(f"{a}/attachment_site").id for a in rig.ARMS}
        self.cam_id = {c: m.camera(_MJ_CAMERA[c]).id for c in CAMERAS}
        # The cameras in the observations (``front_size=0``: wrist cameras only).
        self.cameras = tuple(c for c in CAMERAS if self._size(c) > 0)
        self._gripper_bodies = {a: self._subtree_bodies(m.body(f"{a}/gripper_base_mount").id) for a in rig.ARMS}
        self._object_bodies = {m.body(b).id for b in task.object_bodies}
        self._object_ids = np.array(sorted(self._object_bodies), dtype=int)
        self._body_role = np.zeros(m.nbody, dtype=np.int8)
        self._body_role[self._object_ids] = 1
        for role, arm in ((2, "left"), (3, "right")):
            self._body_role[sorted(self._gripper_bodies[arm])] = role
        self._step_contact = {a: False for a in rig.ARMS}

        lo = np.concatenate([np.r_[m.actuator_ctrlrange[self.arm_act[a], 0], 0.0] for a in rig.ARMS])
        hi = np.concatenate([np.r_[m.actuator_ctrlrange[self.arm_act[a], 1], 1.0] for a in rig.ARMS])
        self.action_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
        pix = {c: spaces.Box(0, 255, (*(self._size(c),) * 2, 3), dtype=np.uint8) for c in self.cameras}
        obs = {"pixels": spaces.Dict(pix), "agent_pos": spaces.Box(-np.inf, np.inf, (14,), dtype=np.float32)}
        if depth:
            obs["depth"] = spaces.Dict(
                {c: spaces.Box(0, np.inf, (self._size(c), self._size(c), 1), dtype=np.float32) for c in CAMERAS[:2]}
            )
        self.observation_space = spaces.Dict(obs)
        self._renderers: dict[int, mujoco.Renderer] = {}
        self._last_action = self.home_action()
        self._last_pixels: dict[str, np.ndarray] = {}
        self._steps = 0

    # ------------------------------------------------------------------ helpers
    def _size(self, cam: str) -> int:
        return self.render_cfg.front_size if cam == "front" else self.render_cfg.wrist_size

    def _subtree_bodies(self, root: int) -> set[int]:
        out = {root}
        for b in range(self.model.nbody):
            p = b
            while p != 0:
                if p == root:
                    out.add(b)
                    break
                p = self.model.body_parentid[p]
        return out

    def _renderer(self, size: int) -> mujoco.Renderer:
        if size not in self._renderers:
            self._renderers[size] = gl.make_renderer(self.model, size, size)
        return self._renderers[size]

    def home_action(self) -> np.ndarray:
        return np.concatenate([np.r_[rig.HOME_QPOS, 0.0] for _ in rig.ARMS]).astype(np.float32)

    # ------------------------------------------------------------------ state
    def joint_state(self) -> np.ndarray:
        """``agent_pos``: 6 joint angles + gripper opening in [0, 1] per arm, left first."""
        d = self.data
        parts = []
        for a in rig.ARMS:
            grip = d.qpos[self.driver_qpos_adr[a]] / rig.GRIPPER_DRIVER_MAX
            parts.append(np.r_[d.qpos[self.arm_qpos_adr[a]], np.clip(grip, 0.0, 1.0)])
        return np.concatenate(parts).astype(np.float32)

    def camera_pose(self, cam: str) -> np.ndarray:
        """Camera-to-world 4x4 in OpenCV axes (see ``rig`` for the conventions)."""
        i = self.cam_id[cam]
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[i].reshape(3, 3)
        pose[:3, 3] = self.data.cam_xpos[i]
        return pose @ rig.OPENGL_TO_OPENCV

    def site_pose(self, site: int) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3] = self.data.site_xmat[site].reshape(3, 3)
        pose[:3, 3] = self.data.site_xpos[site]
        return pose

    def gripper_object_contact(self) -> dict[str, bool]:
        """Does each gripper touch a task object *now* (the current MuJoCo contacts)?"""
        left, right = self._contact_now()
        return {"left": left, "right": right}

    def _contact_now(self) -> tuple[bool, bool]:
        # Hot path (once per physics substep): a per-body role table instead of set lookups.
        d = self.data
        n = d.ncon
        if n == 0 or not len(self._object_ids):
            return False, False
        r1 = self._body_role[self.model.geom_bodyid[d.contact.geom1[:n]]]
        r2 = self._body_role[self.model.geom_bodyid[d.contact.geom2[:n]]]
        pair = r1 * r2  # object = 1, left gripper = 2, right gripper = 3: 2 / 3 only for gripper-object
        return bool(np.any(pair == 2)), bool(np.any(pair == 3))

    def step_contact(self) -> dict[str, bool]:
        """Ground truth for the contact decomposition: did each gripper touch a task object at any physics
        substep of the control step that led to the current frame?

        Why not the instantaneous contact: a gripper pushing a box makes and breaks contact between the
        50 substeps of a 10 Hz step, so the instant after the step flickers while the *state* is
        contact-rich throughout (benchmarks/contacts.py measured the flicker on the pushing tasks).
        """
        return dict(self._step_contact)

    def place_free_body(self, joint: str, pos, yaw: float = 0.0) -> None:
        """Put a free-jointed object at ``pos`` (world) turned by ``yaw`` about z: every task's reset does this."""
        adr = self.model.jnt_qposadr[self.model.joint(joint).id]
        self.data.qpos[adr : adr + 7] = [*pos, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]

    def sim_state(self) -> np.ndarray:
        """Full physics state (time, qpos, qvel, act, mocap): enough to re-render this frame."""
        spec = _SIM_STATE
        out = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, out, spec)
        return out

    def set_sim_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, self.data, np.asarray(state, dtype=np.float64), _SIM_STATE)
        mujoco.mj_forward(self.model, self.data)

    def render_camera(self, cam: str, depth: bool = False, size: int | None = None) -> np.ndarray:
        r = self._renderer(size or self._size(cam))
        r.update_scene(self.data, camera=self.cam_id[cam])
        if not depth:
            return r.render()
        r.enable_depth_rendering()
        try:
            return r.render()[..., None].astype(np.float32)
        finally:
            r.disable_depth_rendering()

    def render_rgbd(self, cam: str) -> tuple[np.ndarray, np.ndarray]:
        """RGB and metric depth from ONE rasterisation (``mujoco.Renderer`` draws the scene twice).

        Reading colour and depth buffers of the same frame halves the cost of the wrist
        RGB-D views on CPU rendering; the depth conversion mirrors ``mujoco.Renderer``'s
        reverse-Z formula.
        """
        r = self._renderer(self._size(cam))
        r.update_scene(self.data, camera=self.cam_id[cam])
        if r._gl_context:
            r._gl_context.make_current()
        h, w = r.height, r.width
        rgb = np.empty((h, w, 3), np.uint8)
        z = np.empty((h, w), np.float32)
        mujoco.mjr_render(r._rect, r.scene, r._mjr_context)
        mujoco.mjr_readPixels(rgb, z, r._rect, r._mjr_context)
        extent = self.model.stat.extent
        near = np.float32(self.model.vis.map.znear * extent)
        far = np.float32(self.model.vis.map.zfar * extent)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        depth = (d / (z.astype(np.float64) + c)).astype(np.float32)
        return np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(depth[::-1, :, None])

    def _obs(self) -> dict[str, Any]:
        obs: dict[str, Any] = {"pixels": {}, "agent_pos": self.joint_state()}
        if self.depth:
            obs["depth"] = {}
        for c in self.cameras:
            size = self._size(c)
            if not self.render_images:
                obs["pixels"][c] = np.zeros((size, size, 3), np.uint8)
                if self.depth and c != "front":
                    obs["depth"][c] = np.zeros((size, size, 1), np.float32)
            elif self.depth and c != "front":
                obs["pixels"][c], obs["depth"][c] = self.render_rgbd(c)
            elif c != "front" and self.render_cfg.wrist_render_size not in (0, size):
                big = self.render_camera(c, size=self.render_cfg.wrist_render_size)
                obs["pixels"][c] = cv2.resize(big, (size, size), interpolation=cv2.INTER_AREA)
            else:
                obs["pixels"][c] = self.render_camera(c)
        self._last_pixels = obs["pixels"]
        return obs

    # ------------------------------------------------------------------ gym API
    def _apply(self, action: np.ndarray) -> None:
        for i, a in enumerate(rig.ARMS):
            self.data.ctrl[self.arm_act[a]] = action[7 * i : 7 * i + 6]
            self.data.ctrl[self.grip_act[a]] = float(np.clip(action[7 * i + 6], 0, 1)) * rig.GRIPPER_CTRL_MAX

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        for a in rig.ARMS:
            self.data.qpos[self.arm_qpos_adr[a]] = rig.HOME_QPOS
        self._last_action = self.home_action()
        self._apply(self._last_action)
        mujoco.mj_forward(self.model, self.data)
        self.task.reset_objects(self, self.np_random)
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_step(self.model, self.data, nstep=50)  # let objects settle before the first frame
        mujoco.mj_forward(self.model, self.data)
        self._step_contact = self.gripper_object_contact()
        self._steps = 0
        return self._obs(), self._info()

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(14)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action contains NaN/inf: {action}")
        action = np.clip(action, self.action_space.low, self.action_space.high)
        self._apply(action)
        self._last_action = action.astype(np.float32)
        left = right = False
        for _ in range(self.n_substeps):
            mujoco.mj_step(self.model, self.data)
            l_now, r_now = self._contact_now()
            left, right = left or l_now, right or r_now
        # mj_step leaves poses/contacts from *before* its last integration: recompute them so
        # images, camera poses, contacts and qpos all describe the same instant.
        mujoco.mj_forward(self.model, self.data)
        l_now, r_now = self._contact_now()
        self._step_contact = {"left": left or l_now, "right": right or r_now}
        self._steps += 1
        success = bool(self.task.is_success(self))
        return self._obs(), float(success), success, False, self._info(success)

    def _info(self, success: bool = False) -> dict[str, Any]:
        return {"is_success": success, "contact": self.step_contact()}

    def render(self):
        """The front view; without a front camera, the two wrist views of the last observation side by side
        (what the policy saw, at no extra rendering cost: lerobot-eval records videos of its first episodes)."""
        if self.render_mode != "rgb_array":
            return None
        if "front" in self.cameras:
            return self.render_camera("front")
        if not self._last_pixels:
            self._last_pixels = {c: self.render_camera(c) for c in self.cameras}
        return np.concatenate([self._last_pixels[c] for c in ("left_wrist", "right_wrist")], axis=1)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    # -------------------------------------------------------------- rig export
    def rig_description(self) -> dict[str, Any]:
        """The rig as data (base poses, camera mounts, intrinsics), measured from the compiled model."""
        mujoco.mj_forward(self.model, self.data)
        base, mount, ee = {}, {}, None
        for a in rig.ARMS:
            b = np.eye(4)
            b[:3, :3] = self.data.xmat[self.model.body(f"{a}/base").id].reshape(3, 3)
            b[:3, 3] = self.data.xpos[self.model.body(f"{a}/base").id]
            flange = self.site_pose(self.flange_site[a])
            base[a] = b.tolist()
            mount[a] = (np.linalg.inv(flange) @ self.camera_pose(f"{a}_wrist")).tolist()
            ee = (np.linalg.inv(flange) @ self.site_pose(self.pinch_site[a])).tolist()
        intr = {
            c: rig.intrinsics(self._size(c), self._size(c), float(self.model.cam_fovy[self.cam_id[c]]))
            for c in self.cameras
        }
        return rig.RigDescription(
            base_pose=base, wrist_camera_mount=mount, end_effector_offset=ee, intrinsics=intr
        ).to_dict()
