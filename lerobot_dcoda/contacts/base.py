"""The contact-decomposition interface: episode inputs, per-arm results, and a registry of methods.

D-CODA (paper §III-B, "Camera Perturbation Sampling") splits every demonstration into
*contactless* states, which get independent random camera perturbations per arm, and
*contact-rich* states, where a gripper touches the manipulated object and both arms must move
together (one shared translation found by constrained optimisation). A frame is contact-rich when
EITHER arm touches the object. The paper detects contact from SAM2 gripper masks plus depth, or
with SSIM when there is no depth; SAM2 weights are not obtainable offline, so this package offers
several interchangeable detectors behind one small interface:

* a :class:`ContactMethod` looks at one episode (:class:`ContactInputs`: state, action and,
  optionally, wrist RGB / metric depth per arm) and returns a :class:`ContactResult` with a boolean
  per frame and arm;
* methods that need dataset-level calibration (the gripper masks) implement :meth:`ContactMethod.fit`,
  which sees every episode once before any :meth:`~ContactMethod.detect` call;
* methods register under a name (:func:`register_method`) so that configs and the CLI can pick one
  with a string.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

ARMS: tuple[str, str] = ("left", "right")


class ContactInputError(ValueError):
    """The episode lacks what the chosen method needs (e.g. depth for the depth method)."""


class MissingDependencyError(ImportError):
    """An optional backend (SAM2) is not installed or has no local checkpoint."""


@dataclass(frozen=True)
class ArmIndices:
    """Where one arm lives in the state and action vectors (arm joints, then the gripper if any)."""

    state_joints: tuple[int, ...]
    action_joints: tuple[int, ...]
    state_gripper: int | None
    action_gripper: int | None


# The simulator's rig and ALOHA-style datasets: 6 joints + gripper per arm, left arm first.
DEFAULT_ARMS: dict[str, ArmIndices] = {
    "left": ArmIndices(tuple(range(6)), tuple(range(6)), 6, 6),
    "right": ArmIndices(tuple(range(7, 13)), tuple(range(7, 13)), 13, 13),
}


@dataclass
class ContactInputs:
    """Everything a contact method may look at for one episode of ``T`` frames.

    ``rgb[arm]`` is ``uint8 (T, H, W, 3)``; ``depth[arm]`` is ``float32 (T, H, W)`` in **metres**
    (LeRobot's ``__getitem__`` returns depth in millimetres: use :meth:`from_arrays` with
    ``depth_unit="mm"`` for those). Gripper values follow the dataset convention 0 = open,
    1 = closed (the simulator's and the robot profiles' normalised form).
    """

    state: np.ndarray
    action: np.ndarray
    arms: dict[str, ArmIndices] = field(default_factory=lambda: dict(DEFAULT_ARMS))
    rgb: dict[str, np.ndarray] | None = None
    depth: dict[str, np.ndarray] | None = None
    fps: float = 10.0
    episode_index: int = 0

    def __post_init__(self) -> None:
        self.state = np.asarray(self.state, dtype=np.float64)
        self.action = np.asarray(self.action, dtype=np.float64)
        if self.state.ndim != 2 or self.action.shape != self.state.shape[:1] + self.action.shape[1:]:
            raise ContactInputError(
                f"state and action must be (T, D) with the same T; got {self.state.shape} and {self.action.shape}."
            )
        for name, group in (("rgb", self.rgb), ("depth", self.depth)):
            if group is None:
                continue
            for arm in ARMS:
                if arm not in group:
                    raise ContactInputError(f"{name} has no {arm!r} camera (keys: {sorted(group)}).")
                if len(group[arm]) != len(self):
                    raise ContactInputError(f"{name}[{arm!r}] has {len(group[arm])} frames, state has {len(self)}.")

    def __len__(self) -> int:
        return len(self.state)

    def gripper(self, arm: str, source: str = "state") -> np.ndarray | None:
        """The arm's gripper opening (state) or command (action) over time, or None without a gripper."""
        idx = self.arms[arm].state_gripper if source == "state" else self.arms[arm].action_gripper
        vec = self.state if source == "state" else self.action
        return None if idx is None else vec[:, idx]

    @classmethod
    def from_arrays(
        cls,
        state: np.ndarray,
        action: np.ndarray,
        *,
        rgb: dict[str, np.ndarray] | None = None,
        depth: dict[str, np.ndarray] | None = None,
        depth_unit: str = "m",
        arms: dict[str, ArmIndices] | None = None,
        fps: float = 10.0,
        episode_index: int = 0,
    ) -> ContactInputs:
        """Build inputs from plain arrays; depth may be ``(T, H, W)`` or ``(T, H, W, 1)``, in m or mm."""
        if depth_unit not in ("m", "mm"):
            raise ValueError(f"depth_unit must be 'm' or 'mm', not {depth_unit!r}.")
        scale = 1e-3 if depth_unit == "mm" else 1.0
        dep = None
        if depth is not None:
            dep = {}
            for arm, d in depth.items():
                d = np.asarray(d, dtype=np.float32)
                dep[arm] = (d[..., 0] if d.ndim == 4 else d) * np.float32(scale)
        return cls(state, action, dict(arms or DEFAULT_ARMS), rgb, dep, fps, episode_index)

    @classmethod
    def from_episode(cls, episode: Any, fps: float = 10.0) -> ContactInputs:
        """Inputs from a decoded :class:`lerobot_dcoda.dataset.reader.EpisodeData` (depth already in metres)."""
        lay = episode.layout

        def arm(state_slice: Any, action_slice: Any) -> ArmIndices:
            return ArmIndices(
                tuple(state_slice.joint_indices),
                tuple(action_slice.joint_indices),
                state_slice.gripper_index,
                action_slice.gripper_index,
            )

        arms = {"left": arm(lay.state_left, lay.action_left), "right": arm(lay.state_right, lay.action_right)}
        rgb = {"left": episode.left_rgb, "right": episode.right_rgb}
        depth = None
        if lay.has_depth:
            depth = {"left": episode.left_depth, "right": episode.right_depth}
        return cls(episode.state, episode.action, arms, rgb, depth, fps, int(episode.episode_index))


@dataclass
class ContactResult:
    """Per-frame, per-arm contact flags of one episode, plus the method's continuous score."""

    per_arm: np.ndarray  # bool (T, 2): columns left, right
    method: str
    score: np.ndarray | None = None  # float (T, 2), larger = more contact-like; None if the method has none
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def left(self) -> np.ndarray:
        return self.per_arm[:, 0]

    @property
    def right(self) -> np.ndarray:
        return self.per_arm[:, 1]

    @property
    def combined(self) -> np.ndarray:
        """D-CODA's decomposition: a frame is contact-rich if either arm touches the object."""
        return self.per_arm.any(axis=1)


class ContactMethod(abc.ABC):
    """One way of deciding, per frame and arm, whether the gripper touches the manipulated object."""

    name: ClassVar[str]
    #: what the method reads from :class:`ContactInputs`: a subset of {"state", "action", "rgb", "depth"}
    needs: ClassVar[frozenset[str]] = frozenset({"state", "action"})

    def fit(self, episodes: Sequence[ContactInputs]) -> ContactMethod:
        """Dataset-level calibration (e.g. gripper masks); the default needs none."""
        return self

    @abc.abstractmethod
    def detect(self, episode: ContactInputs) -> ContactResult:
        """Contact flags for every frame of ``episode``."""

    def check(self, episode: ContactInputs) -> None:
        """Raise :class:`ContactInputError` if ``episode`` lacks an input this method needs."""
        if "depth" in self.needs and episode.depth is None:
            raise ContactInputError(
                f"Contact method {self.name!r} needs wrist depth maps, and this dataset has none. Use an RGB-only "
                f"method instead (e.g. 'ssim' or 'proprio'), or record with depth (`lerobot-dcoda record` does by "
                f"default; available methods: {', '.join(available_methods())})."
            )
        if "rgb" in self.needs and episode.rgb is None:
            raise ContactInputError(f"Contact method {self.name!r} needs the wrist RGB images.")


_REGISTRY: dict[str, Callable[..., ContactMethod]] = {}


def register_method(name: str) -> Callable[[type[ContactMethod]], type[ContactMethod]]:
    """Class decorator: make a :class:`ContactMethod` available as ``get_method(name)``."""

    def deco(cls: type[ContactMethod]) -> type[ContactMethod]:
        if name in _REGISTRY:
            raise ValueError(f"A contact method named {name!r} is already registered.")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_methods() -> list[str]:
    """Names accepted by :func:`get_method` / ``detect_contacts(method=...)``."""
    return sorted(_REGISTRY)


def get_method(name: str, **params: Any) -> ContactMethod:
    """A fresh instance of the method registered as ``name``, with its parameters overridden by ``params``."""
    if name not in _REGISTRY:
        raise ValueError(f"Unknown contact method {name!r}; available: {', '.join(available_methods())}.")
    return _REGISTRY[name](**params)


def precision_recall_f1(pred: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    """Frame-level scores of boolean predictions against ground truth (1.0 when both are empty)."""
    pred, truth = np.asarray(pred, bool).ravel(), np.asarray(truth, bool).ravel()
    tp = float(np.sum(pred & truth))
    fp, fn = float(np.sum(pred & ~truth)), float(np.sum(~pred & truth))
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1
