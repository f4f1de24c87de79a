"""One interface for every novel-view synthesizer (issue 4 item 4), with a registry by name.

Why one interface: D-CODA's stage (i) (paper Sec. III-A) maps BOTH source wrist images and BOTH camera
pose changes to both target images at once; the learned joint model (``dcoda``), the per-arm baseline
(``dmd``), the training-free ``warp``, the ``identity`` control and the simulator ``oracle`` must be
interchangeable so that the augmentation pipeline and the benchmark (``benchmarks/nvs_quality.py``) can
swap them by a string, exactly as LeRobot picks policies and environments (draccus ``ChoiceRegistry`` /
``register_subclass``), e.g. ``--synthesizer.type=warp``.

Conventions (those of :mod:`lerobot_dcoda.robots.poses`): the perturbation ``T`` of an arm is a 4x4 in
that arm's *camera frame*, the target camera is ``C' = C T``; camera axes are OpenCV (x right, y down,
z forward); depth is metric z-depth along the optical axis, in metres. Intrinsics use the rig's
convention (MuJoCo's, ``gym_dcoda.rig.intrinsics``): the principal point ``cx = W / 2`` is the image
centre, i.e. pixel ``j`` covers ``[j, j + 1)`` and its centre is at ``u = j + 0.5``.

Everything is batched over frames AND arms: each per-arm array has the batch ``B`` first, and sample
``i`` of every array belongs to the same frame (the reference implementation misaligns conditioning
within a batch, FACTS.md §2; ``tests/test_synthesis.py`` permutes a batch to prove we do not).
"""

from __future__ import annotations

import abc
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import draccus
import numpy as np

from ..robots.poses import as_pose

ARMS: tuple[str, str] = ("left", "right")


class SynthesisInputError(ValueError):
    """The batch handed to a synthesizer is malformed or lacks what that synthesizer needs."""


class MissingDepthError(SynthesisInputError):
    """A depth-based synthesizer (``warp``) was given an RGB-only batch."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one wrist camera, in the rig's convention (pixel ``j`` centred at ``j + 0.5``)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_any(cls, value: Intrinsics | Mapping[str, float] | np.ndarray, width: int, height: int) -> Intrinsics:
        """Accept an :class:`Intrinsics`, a profile / rig dict (``fx fy cx cy [width height]``) or a 3x3 K."""
        if isinstance(value, Intrinsics):
            return value
        if isinstance(value, Mapping):
            return cls(
                float(value["fx"]),
                float(value["fy"]),
                float(value["cx"]),
                float(value["cy"]),
                int(value.get("width", width)),
                int(value.get("height", height)),
            )
        k = np.asarray(value, dtype=np.float64)
        if k.shape != (3, 3):
            raise SynthesisInputError(f"intrinsics must be a dict (fx, fy, cx, cy) or a 3x3 K matrix, got {k.shape}")
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), width, height)

    def scaled_to(self, width: int, height: int) -> Intrinsics:
        """The same camera at another image size (datasets may store wrist images smaller than the profile)."""
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class SimContext:
    """What the ``oracle`` needs to re-render a frame from a perturbed camera (simulator datasets only).

    ``env`` is a ``gym_dcoda`` environment of the dataset's task, rendering wrist images of the batch's
    size. Per sample ``i``: ``sim_state[i]`` is the recorded ``sim.state``; ``joints[arm][i]`` the arm's
    relabelled joints (IK of ``E' = C T C^-1 E``, from :func:`lerobot_dcoda.perturb.relabel.relabel_episode`;
    None: the arms stay exactly as recorded, for ``T = I``);
    ``object_shift[i]`` the world translation applied to the jointly grasped objects (the shared
    contact-rich translation Δ, zeros for contactless frames); ``source_camera_pose[arm][i]`` the ``C``
    the perturbation was sampled for (default: the camera pose at the recorded state). ``objects`` names
    the free-floating bodies moved by ``object_shift`` (default: the task's ``object_bodies``).
    """

    env: Any
    sim_state: np.ndarray
    joints: dict[str, np.ndarray] | None = None
    object_shift: np.ndarray | None = None
    source_camera_pose: dict[str, np.ndarray] | None = None
    objects: Sequence[str] | None = None
    cameras: dict[str, str] | None = None

    def camera(self, arm: str) -> str:
        return (self.cameras or {}).get(arm, f"{arm}_wrist")

    def take(self, idx: np.ndarray) -> SimContext:
        """The context of the samples ``idx`` (same env)."""
        return replace(
            self,
            sim_state=self.sim_state[idx],
            joints=None if self.joints is None else {a: v[idx] for a, v in self.joints.items()},
            object_shift=None if self.object_shift is None else self.object_shift[idx],
            source_camera_pose=None
            if self.source_camera_pose is None
            else {a: v[idx] for a, v in self.source_camera_pose.items()},
        )


@dataclass
class SynthesisBatch:
    """A batch of augmented pairs: per arm, ``B`` source views and the camera perturbation of each.

    * ``images[arm]``: ``uint8 (B, H, W, 3)`` source wrist RGB;
    * ``perturbations[arm]``: ``(B, 4, 4)`` camera-frame ``T`` (target camera ``C T``);
    * ``intrinsics[arm]``: :class:`Intrinsics`, a profile dict or a 3x3 K (scaled to the image size);
    * ``depth[arm]`` (optional): ``float (B, H, W)`` metric z-depth in metres (LeRobot returns mm: divide);
    * ``gripper_masks[arm]`` (optional): ``bool (B, H, W)`` or ``(H, W)``, True on the arm's own gripper
      (and anything else rigidly attached to the camera), which stays fixed in the image (FACTS.md §7);
    * ``part_labels[arm]`` / ``part_motions[arm]`` (optional): ``int (B, H, W)`` rigid-part id of every
      source pixel (0: static scene) and ``(B, L, 4, 4)`` each part's motion in the arm's SOURCE camera frame
      (``X -> A_l X``, ``A_0 = I``): scene parts that move between source and target, such as the OTHER arm
      (moved by its own perturbation) or a grasped object (moved with both grippers). Depth warping treats
      unlabelled content as static;
    * ``sim`` (optional): the :class:`SimContext` for the ``oracle`` (and simulator masks / motions).
    """

    images: dict[str, np.ndarray]
    perturbations: dict[str, np.ndarray]
    intrinsics: dict[str, Any]
    depth: dict[str, np.ndarray] | None = None
    gripper_masks: dict[str, np.ndarray] | None = None
    part_labels: dict[str, np.ndarray] | None = None
    part_motions: dict[str, np.ndarray] | None = None
    sim: SimContext | None = None

    @property
    def arms(self) -> list[str]:
        return list(self.images)

    @property
    def batch_size(self) -> int:
        return int(next(iter(self.images.values())).shape[0])

    def validate(self) -> None:
        """Check shapes once at the boundary; normalise intrinsics, poses and masks in place."""
        if not self.images:
            raise SynthesisInputError("the batch has no images")
        b = None
        for arm, img in self.images.items():
            img = np.asarray(img)
            if img.ndim != 4 or img.shape[-1] != 3 or img.dtype != np.uint8:
                raise SynthesisInputError(
                    f"images[{arm!r}] must be uint8 (B, H, W, 3), got {img.dtype} {img.shape} "
                    "(add a batch axis for a single frame)"
                )
            if b is None:
                b = img.shape[0]
            if img.shape[0] != b:
                raise SynthesisInputError(f"images[{arm!r}] has {img.shape[0]} samples, another arm has {b}")
            self.images[arm] = img
            h, w = img.shape[1:3]
            if arm not in self.perturbations:
                raise SynthesisInputError(f"no perturbation for arm {arm!r} (have {sorted(self.perturbations)})")
            t = as_pose(self.perturbations[arm], f"perturbations[{arm!r}]")
            if t.shape != (b, 4, 4):
                raise SynthesisInputError(f"perturbations[{arm!r}] must be (B={b}, 4, 4), got {t.shape}")
            self.perturbations[arm] = t
            if arm not in self.intrinsics:
                raise SynthesisInputError(f"no intrinsics for arm {arm!r}")
            k = Intrinsics.from_any(self.intrinsics[arm], w, h)
            self.intrinsics[arm] = k.scaled_to(w, h)
            if self.depth is not None:
                if arm not in self.depth:
                    raise SynthesisInputError(f"depth given for {sorted(self.depth)} but not for arm {arm!r}")
                d = np.asarray(self.depth[arm], dtype=np.float32)
                if d.ndim == 4 and d.shape[-1] == 1:
                    d = d[..., 0]
                if d.shape != (b, h, w):
                    raise SynthesisInputError(f"depth[{arm!r}] must be (B, H, W) = {(b, h, w)}, got {d.shape}")
                self.depth[arm] = d
            if self.gripper_masks is not None and arm in self.gripper_masks:
                m = np.asarray(self.gripper_masks[arm], dtype=bool)
                if m.shape == (h, w):
                    m = np.broadcast_to(m, (b, h, w))
                if m.shape != (b, h, w):
                    raise SynthesisInputError(
                        f"gripper_masks[{arm!r}] must be (H, W) or (B, H, W) = {(b, h, w)}, got {m.shape}"
                    )
                self.gripper_masks[arm] = m
            if (self.part_labels is None) != (self.part_motions is None):
                raise SynthesisInputError("part_labels and part_motions come together (or neither)")
            if self.part_labels is not None:
                lab = np.asarray(self.part_labels[arm])
                mot = np.asarray(self.part_motions[arm], dtype=np.float64)  # type: ignore[index]
                if lab.shape != (b, h, w) or not np.issubdtype(lab.dtype, np.integer):
                    raise SynthesisInputError(
                        f"part_labels[{arm!r}] must be int (B, H, W) = {(b, h, w)}, got {lab.shape}"
                    )
                if mot.ndim != 4 or mot.shape[0] != b or mot.shape[2:] != (4, 4) or lab.max() >= mot.shape[1]:
                    raise SynthesisInputError(
                        f"part_motions[{arm!r}] must be (B, L, 4, 4) with L > max label, got {mot.shape}"
                    )
                self.part_motions[arm] = mot  # type: ignore[index]

    def take(self, idx: Sequence[int] | np.ndarray) -> SynthesisBatch:
        """The samples ``idx`` of this batch (every per-sample array re-indexed together)."""
        idx = np.asarray(idx)

        def sub(d: dict[str, np.ndarray] | None) -> dict[str, np.ndarray] | None:
            return None if d is None else {a: np.asarray(v)[idx] for a, v in d.items()}

        return SynthesisBatch(
            images=sub(self.images),  # type: ignore[arg-type]
            perturbations=sub(self.perturbations),  # type: ignore[arg-type]
            intrinsics=dict(self.intrinsics),
            depth=sub(self.depth),
            gripper_masks=sub(self.gripper_masks),
            part_labels=sub(self.part_labels),
            part_motions=sub(self.part_motions),
            sim=None if self.sim is None else self.sim.take(idx),
        )


@dataclass
class SynthesisResult:
    """Target views per arm, ``uint8 (B, H, W, 3)``, and what the synthesizer knows about them.

    ``valid[arm]`` (optional, ``bool (B, H, W)``): pixels backed by observed content (source pixels that
    reprojected there, or the fixed gripper) rather than filled in; ``depth[arm]`` (optional): the
    target depth when the synthesizer has one (``oracle``). ``info``: timings and per-method counters.
    """

    images: dict[str, np.ndarray]
    valid: dict[str, np.ndarray] | None = None
    depth: dict[str, np.ndarray] | None = None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class SynthesizerConfig(draccus.ChoiceRegistry):
    """Base of every synthesizer's config; subclasses register by name (``--synthesizer.type=<name>``)."""

    # Seeds any randomness (the learned samplers' noise); the training-free methods are deterministic anyway.
    seed: int = 0

    @property
    def type(self) -> str:
        return self.get_choice_name(self.__class__)


_SYNTHESIZERS: dict[str, type[Synthesizer]] = {}


class Synthesizer(abc.ABC):
    """Maps a :class:`SynthesisBatch` to a :class:`SynthesisResult`; subclasses implement :meth:`_synthesize`.

    ``needs_depth`` / ``needs_sim`` let callers (and the CLI) refuse a dataset before any work;
    ``uses_gripper_masks`` False spares callers making masks the synthesizer would ignore.
    ``evals_per_pair`` is the number of network evaluations per augmented pair (both arms), 0 for the
    training-free methods: the issue's benchmark reports it next to the wall time.
    """

    name: ClassVar[str] = ""
    config_class: ClassVar[type[SynthesizerConfig]] = SynthesizerConfig
    needs_depth: ClassVar[bool] = False
    needs_sim: ClassVar[bool] = False
    uses_gripper_masks: ClassVar[bool] = True
    evals_per_pair: ClassVar[int] = 0

    @property
    def uses_scene_motion(self) -> bool:
        """Whether :attr:`SynthesisBatch.part_labels` / ``part_motions`` (the other arm's motion) change the
        output: callers skip computing them otherwise."""
        return False

    def __init__(self, config: SynthesizerConfig | None = None) -> None:
        self.config = config if config is not None else self.config_class()
        if not isinstance(self.config, self.config_class):
            raise TypeError(f"{type(self).__name__} takes a {self.config_class.__name__}, got {type(self.config)}")

    def check(self, batch: SynthesisBatch) -> None:
        """Raise :class:`SynthesisInputError` if ``batch`` lacks what this synthesizer needs."""
        if self.needs_depth and batch.depth is None:
            raise MissingDepthError(
                f"the {self.name!r} synthesizer reprojects the source through its depth map, but this batch "
                "(dataset) has no wrist depth. Use 'dcoda' (the learned model, which also works from RGB alone) "
                "or 'identity', or record / convert the dataset with wrist depth "
                "(observation.images.<arm>_wrist_depth)."
            )
        if self.needs_sim and batch.sim is None:
            raise SynthesisInputError(
                f"the {self.name!r} synthesizer re-renders frames in the simulator and needs batch.sim "
                "(a SimContext with the env, recorded sim.state and relabelled joints); it only works on "
                "datasets recorded by gym_dcoda with --sim-ground-truth."
            )

    def __call__(self, batch: SynthesisBatch, seed: int | None = None) -> SynthesisResult:
        """Synthesize both arms' target views for every sample; deterministic for a given ``seed``."""
        batch.validate()
        self.check(batch)
        rng = np.random.default_rng(self.config.seed if seed is None else seed)
        t0 = time.perf_counter()
        out = self._synthesize(batch, rng)
        sec = time.perf_counter() - t0
        out.info.setdefault("seconds", sec)
        out.info.setdefault("sec_per_pair", sec / max(batch.batch_size, 1))
        out.info.setdefault("evals_per_pair", self.evals_per_pair)
        return out

    @abc.abstractmethod
    def _synthesize(self, batch: SynthesisBatch, rng: np.random.Generator) -> SynthesisResult: ...


def register_synthesizer(name: str, config_class: type[SynthesizerConfig]):
    """Class decorator: register a :class:`Synthesizer` (and its config, with draccus) under ``name``."""

    def wrap(cls: type[Synthesizer]) -> type[Synthesizer]:
        if name in _SYNTHESIZERS:
            raise ValueError(f"a synthesizer named {name!r} is already registered ({_SYNTHESIZERS[name].__name__})")
        if name not in SynthesizerConfig.get_known_choices():
            SynthesizerConfig.register_subclass(name)(config_class)
        cls.name = name
        cls.config_class = config_class
        _SYNTHESIZERS[name] = cls
        return cls

    return wrap


LEARNED = ("dcoda", "dmd")


def _load_learned() -> None:
    """Register ``dcoda`` / ``dmd`` on first use: their module imports torch and diffusers."""
    if not all(n in _SYNTHESIZERS for n in LEARNED):
        from . import learned  # noqa: F401


def available_synthesizers() -> list[str]:
    """Names of the registered synthesizers, the learned ones included."""
    _load_learned()
    return sorted(_SYNTHESIZERS)


def make_synthesizer(spec: str | SynthesizerConfig, **overrides: Any) -> Synthesizer:
    """A synthesizer from a name (``"warp"``, with config fields as keyword overrides) or from a config."""
    if not isinstance(spec, SynthesizerConfig) and str(spec) in LEARNED:
        _load_learned()
    if isinstance(spec, SynthesizerConfig):
        name = spec.type
        cfg = replace(spec, **overrides) if overrides else spec
    else:
        name = str(spec)
        if name not in _SYNTHESIZERS:
            raise ValueError(f"unknown synthesizer {name!r}; available: {', '.join(available_synthesizers())}")
        cfg = _SYNTHESIZERS[name].config_class(**overrides)
    if name not in _SYNTHESIZERS:
        raise ValueError(f"unknown synthesizer {name!r}; available: {', '.join(available_synthesizers())}")
    return _SYNTHESIZERS[name](cfg)
