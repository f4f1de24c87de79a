"""Find the bimanual layout (wrist cameras, depth, each arm's joints) of a LeRobot dataset from its metadata.

D-CODA needs to know, for any bimanual LeRobot dataset and not only ours, which camera is on which
wrist and which state/action entries belong to which arm. Datasets in the wild spell this in
several ways, so detection works on normalised name tokens rather than on exact keys:

* cameras: ours (``observation.images.left_wrist``), ALOHA (``cam_left_wrist`` next to ``cam_high``),
  and common variants (``left_wrist_cam``, ``wrist_left``, ``left_hand``); depth maps are LeRobot's
  native depth features (``info.is_depth_map``), paired with their wrist camera by name;
* joints: flat name lists (``left_shoulder_pan`` or LeRobot's ``left_shoulder_pan.pos``), ALOHA's
  ``{"motors": [...]}`` dicts, or no names at all (then the first half is the left arm, as in ALOHA).

When nothing matches, :class:`LayoutOverrides` names keys and indices explicitly, and the errors
say which override to set. Only metadata is read here; no frame is decoded.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

IMAGE_PREFIX = "observation.images."
# Token sets, matched against a key or joint name split on '.', '_', '-' and spaces.
WRIST_TOKENS = frozenset({"wrist", "hand", "gripper", "eef"})
GRIPPER_TOKENS = frozenset({"gripper", "grip", "finger", "fingers", "claw"})
LEFT_TOKENS = frozenset({"left", "l"})
RIGHT_TOKENS = frozenset({"right", "r"})
# Suffixes LeRobot robots append to motor names (``left_shoulder_pan.pos``); they carry no side.
_NAME_SUFFIXES = (".pos", ".position", ".angle")


class LayoutError(ValueError):
    """The dataset's metadata does not describe a bimanual robot we can map (see the message for the fix)."""


class NoWristCamerasError(LayoutError):
    """Fewer than two wrist cameras (one per arm) could be identified."""


class OneArmDatasetError(LayoutError):
    """State/action names or dimensions describe a single arm."""


class ShapeMismatchError(LayoutError):
    """State and action do not have the same layout, so joint targets cannot be relabelled per arm."""


OVERRIDE_HINT = (
    "Set the mapping explicitly with LayoutOverrides(left_wrist_key=..., right_wrist_key=...) "
    "(CLI: --left_wrist_key / --right_wrist_key)"
)
INDEX_HINT = (
    "Set the mapping explicitly with LayoutOverrides(left_state_indices=[...], right_state_indices=[...], "
    "left_gripper_index=..., right_gripper_index=...) (CLI: --left_state_indices / --right_state_indices)"
)


@dataclass(frozen=True)
class LayoutOverrides:
    """Explicit mapping for datasets whose names do not follow any known convention.

    Every field left ``None`` is detected. Indices are positions in the full state (or action) vector.
    ``left_action_indices`` / ``right_action_indices`` default to the state indices, which is right
    whenever actions are joint-position targets in the state's order (ALOHA, bi_so, ours).
    """

    left_wrist_key: str | None = None
    right_wrist_key: str | None = None
    left_depth_key: str | None = None
    right_depth_key: str | None = None
    # Ignore depth maps even when the dataset has them (e.g. to test the RGB-only path).
    ignore_depth: bool = False
    state_key: str = "observation.state"
    action_key: str = "action"
    left_state_indices: Sequence[int] | None = None
    right_state_indices: Sequence[int] | None = None
    left_gripper_index: int | None = None
    right_gripper_index: int | None = None
    left_action_indices: Sequence[int] | None = None
    right_action_indices: Sequence[int] | None = None


@dataclass(frozen=True)
class ArmSlice:
    """Where one arm lives in a state or action vector: its arm joints and (optionally) its gripper."""

    joint_indices: tuple[int, ...]
    gripper_index: int | None
    names: tuple[str, ...]

    @property
    def indices(self) -> tuple[int, ...]:
        """All entries of this arm (joints then gripper), in vector order."""
        extra = () if self.gripper_index is None else (self.gripper_index,)
        return tuple(sorted(self.joint_indices + extra))


@dataclass(frozen=True)
class BimanualLayout:
    """Everything the augment stage needs to know about where each arm's data is in a frame."""

    left_wrist_key: str
    right_wrist_key: str
    left_depth_key: str | None
    right_depth_key: str | None
    other_camera_keys: tuple[str, ...]
    state_key: str
    action_key: str
    state_left: ArmSlice
    state_right: ArmSlice
    action_left: ArmSlice
    action_right: ArmSlice
    # How each part was found, for the log and the provenance: "names" | "motors" | "position" | "override".
    joint_source: str
    camera_source: str

    @property
    def has_depth(self) -> bool:
        return self.left_depth_key is not None and self.right_depth_key is not None

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for ``meta/dcoda.json``."""
        return asdict(self)


def tokens(name: str) -> list[str]:
    """Lower-case pieces of a key or joint name: ``observation.images.cam_left_wrist`` -> [..., 'left', 'wrist']."""
    if name.startswith(IMAGE_PREFIX):
        name = name[len(IMAGE_PREFIX) :]
    for suffix in _NAME_SUFFIXES:
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    # Split camelCase too ("LeftWrist"), then on separators.
    name = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()
    return [t for t in re.split(r"[._\-\s/]+", name) if t]


def side_of(name: str) -> str | None:
    """'left', 'right' or None when the name names no side (or both)."""
    toks = set(tokens(name))
    # Glued spellings such as "leftwrist" or "lwrist" are rare but cheap to accept.
    glued = "".join(tokens(name))
    left = bool(toks & LEFT_TOKENS) or glued.startswith("left")
    right = bool(toks & RIGHT_TOKENS) or glued.startswith("right")
    if left == right:
        return None
    return "left" if left else "right"


def flatten_names(names: Any) -> list[str] | None:
    """A feature's ``names`` as a flat list of strings, whatever the convention.

    ``["a", "b"]`` (flat, ours and bi_so), ``{"motors": ["a", "b"]}`` (ALOHA) and dicts of several lists
    (concatenated in order) are accepted; ``None`` or anything else means "no usable names".
    """
    if names is None:
        return None
    if isinstance(names, Mapping):
        out: list[str] = []
        for value in names.values():
            sub = flatten_names(value)
            if sub is None:
                return None
            out.extend(sub)
        return out or None
    if isinstance(names, (list, tuple)) and all(isinstance(n, str) for n in names):
        return list(names)
    return None


def is_depth_feature(ft: Mapping[str, Any]) -> bool:
    """LeRobot's own depth marker (``info.is_depth_map``, or the legacy ``video_info`` spelling)."""
    info = ft.get("info") or {}
    legacy = ft.get("video_info") or {}
    return bool(info.get("is_depth_map") or info.get("video.is_depth_map") or legacy.get("video.is_depth_map"))


def camera_keys(features: Mapping[str, Mapping[str, Any]]) -> list[str]:
    return [k for k, ft in features.items() if ft.get("dtype") in ("image", "video")]


def _is_wrist(key: str) -> bool:
    return bool(set(tokens(key)) & WRIST_TOKENS)


def _pick_wrist(candidates: list[str], side: str) -> list[str]:
    return [k for k in candidates if side_of(k) == side]


def _detect_cameras(
    features: Mapping[str, Mapping[str, Any]], ov: LayoutOverrides
) -> tuple[str, str, str | None, str | None, tuple[str, ...], str]:
    cams = camera_keys(features)
    depth = [k for k in cams if is_depth_feature(features[k])]
    rgb = [k for k in cams if k not in depth and "depth" not in tokens(k)]
    for key in (ov.left_wrist_key, ov.right_wrist_key, ov.left_depth_key, ov.right_depth_key):
        if key is not None and key not in cams:
            raise NoWristCamerasError(f"Override camera key {key!r} is not a camera of this dataset; cameras: {cams}.")

    source = "override" if ov.left_wrist_key and ov.right_wrist_key else "names"
    wrists = [k for k in rgb if _is_wrist(k)]
    found: dict[str, str | None] = {}
    for side, given in (("left", ov.left_wrist_key), ("right", ov.right_wrist_key)):
        if given is not None:
            found[side] = given
            continue
        matches = _pick_wrist(wrists, side)
        if len(matches) > 1:
            raise NoWristCamerasError(
                f"Several {side} wrist cameras match: {matches}; cannot tell which one D-CODA should use. "
                + OVERRIDE_HINT
                + "."
            )
        found[side] = matches[0] if matches else None
    if found["left"] is None or found["right"] is None:
        have = [k for k in (found["left"], found["right"]) if k]
        what = "No wrist cameras" if not have else f"Only one wrist camera ({have[0]})"
        raise NoWristCamerasError(
            f"{what} found: D-CODA synthesises a view for each arm's wrist camera. Camera keys in this dataset: "
            f"{cams or 'none'}; a wrist camera's key names a side and 'wrist' (e.g. observation.images.left_wrist, "
            f"observation.images.cam_left_wrist, observation.images.wrist_right). {OVERRIDE_HINT}."
        )
    if found["left"] == found["right"]:
        raise NoWristCamerasError(f"Left and right wrist camera are the same key {found['left']!r}. {OVERRIDE_HINT}.")
    if any("cam" in tokens(k) for k in (found["left"], found["right"])):
        source = source if source == "override" else "aloha"

    depth_keys: dict[str, str | None] = {"left": None, "right": None}
    if not ov.ignore_depth:
        for side, given in (("left", ov.left_depth_key), ("right", ov.right_depth_key)):
            if given is not None:
                depth_keys[side] = given
                continue
            rgb_key = found[side]
            assert rgb_key is not None
            # Prefer '<rgb key>_depth' (ours, LeRobot's RealSense naming); else a depth map naming the same side+wrist.
            exact = [k for k in depth if k in (f"{rgb_key}_depth", f"{rgb_key}.depth")]
            loose = [k for k in depth if _is_wrist(k) and side_of(k) == side]
            pick = exact or loose
            depth_keys[side] = pick[0] if len(pick) == 1 else None
        if (depth_keys["left"] is None) != (depth_keys["right"] is None):
            # Depth for one arm only is useless for a method that treats both arms alike; use RGB only.
            depth_keys = {"left": None, "right": None}
    used = {found["left"], found["right"], depth_keys["left"], depth_keys["right"]}
    others = tuple(k for k in cams if k not in used)
    return found["left"], found["right"], depth_keys["left"], depth_keys["right"], others, source  # type: ignore[return-value]


def _dim(features: Mapping[str, Mapping[str, Any]], key: str) -> int:
    if key not in features:
        raise LayoutError(
            f"Feature {key!r} not in the dataset (features: {sorted(features)}). "
            "Set LayoutOverrides(state_key=..., action_key=...) if it is stored under another name."
        )
    shape = tuple(features[key]["shape"])
    if len(shape) != 1:
        raise LayoutError(f"Feature {key!r} has shape {shape}; a flat joint vector is expected.")
    return int(shape[0])


def _gripper_in(names: list[str] | None, indices: Sequence[int]) -> int | None:
    if names is None:
        return None
    hits = [i for i in indices if set(tokens(names[i])) & GRIPPER_TOKENS]
    return hits[-1] if hits else None


def _arm(indices: Sequence[int], gripper: int | None, names: list[str] | None) -> ArmSlice:
    indices = [int(i) for i in indices]
    if gripper is not None and gripper not in indices:
        raise LayoutError(f"Gripper index {gripper} is not among the arm's indices {indices}. {INDEX_HINT}.")
    joints = tuple(i for i in indices if i != gripper)
    return ArmSlice(joints, gripper, tuple(names[i] for i in indices) if names else ())


def _split_by_names(names: list[str]) -> tuple[list[int], list[int], list[str]]:
    left = [i for i, n in enumerate(names) if side_of(n) == "left"]
    right = [i for i, n in enumerate(names) if side_of(n) == "right"]
    unsided = [n for n in names if side_of(n) is None]
    return left, right, unsided


def _detect_arms(
    key: str,
    features: Mapping[str, Mapping[str, Any]],
    left_given: Sequence[int] | None,
    right_given: Sequence[int] | None,
    ov: LayoutOverrides,
) -> tuple[ArmSlice, ArmSlice, str]:
    dim = _dim(features, key)
    raw = features[key].get("names")
    names = flatten_names(raw)
    if names is not None and len(names) != dim:
        names = None  # names that do not match the shape cannot be trusted for indexing
    if left_given is not None and right_given is not None:
        bad = [i for i in (*left_given, *right_given) if not 0 <= int(i) < dim]
        if bad:
            raise LayoutError(f"Override indices {bad} are outside {key!r} of dimension {dim}.")
        lg = ov.left_gripper_index if ov.left_gripper_index in left_given else _gripper_in(names, left_given)
        rg = ov.right_gripper_index if ov.right_gripper_index in right_given else _gripper_in(names, right_given)
        lg = lg if lg is not None else int(left_given[-1])
        rg = rg if rg is not None else int(right_given[-1])
        return _arm(left_given, lg, names), _arm(right_given, rg, names), "override"

    if names is not None:
        left, right, unsided = _split_by_names(names)
        source = "motors" if isinstance(raw, Mapping) else "names"
        if left and right:
            lg = _gripper_in(names, left)
            rg = _gripper_in(names, right)
            return _arm(left, lg, names), _arm(right, rg, names), source
        if left or right or not unsided or dim <= 8:
            only = "left" if left else "right" if right else None
            raise OneArmDatasetError(
                f"{key!r} looks like a single arm: dimension {dim}, names {names}"
                + (f" (all on the {only} side)" if only else " (no name says left or right)")
                + ". D-CODA augments bimanual datasets (one arm each side, e.g. ALOHA, bi_so). "
                + INDEX_HINT
                + " if this really is a two-arm robot."
            )
    # No usable names: ALOHA's convention, left arm first, gripper last in each half.
    if dim % 2 or dim < 4:
        raise OneArmDatasetError(
            f"{key!r} has dimension {dim} and no per-joint names, so it cannot be split into two arms by position "
            f"(an even dimension >= 4 is needed; a single arm has 6-7 joints). {INDEX_HINT}."
        )
    half = dim // 2
    left, right = list(range(half)), list(range(half, dim))
    return _arm(left, left[-1], names), _arm(right, right[-1], names), "position"


def detect_layout(
    features: Mapping[str, Mapping[str, Any]], overrides: LayoutOverrides | None = None
) -> BimanualLayout:
    """The bimanual layout of a dataset from its ``features`` (``LeRobotDatasetMetadata.features``).

    Raises a :class:`LayoutError` subclass whose message lists what was found and the override to set.
    """
    ov = overrides or LayoutOverrides()
    left_cam, right_cam, left_depth, right_depth, others, cam_source = _detect_cameras(features, ov)
    s_left, s_right, s_source = _detect_arms(ov.state_key, features, ov.left_state_indices, ov.right_state_indices, ov)
    state_dim, action_dim = _dim(features, ov.state_key), _dim(features, ov.action_key)
    a_left_given = ov.left_action_indices
    a_right_given = ov.right_action_indices
    if a_left_given is None and ov.left_state_indices is not None and action_dim == state_dim:
        a_left_given, a_right_given = ov.left_state_indices, ov.right_state_indices
    if action_dim != state_dim and (a_left_given is None or a_right_given is None):
        raise ShapeMismatchError(
            f"{ov.state_key!r} has shape ({state_dim},) but {ov.action_key!r} has shape ({action_dim},): D-CODA "
            "relabels actions as joint targets in the state's space, so both must hold the same joints. Pass "
            "LayoutOverrides(left_action_indices=[...], right_action_indices=[...]) to say which action entries "
            "are each arm's joint targets."
        )
    a_left, a_right, _ = _detect_arms(ov.action_key, features, a_left_given, a_right_given, ov)
    if len(a_left.indices) != len(s_left.indices) or len(a_right.indices) != len(s_right.indices):
        raise ShapeMismatchError(
            f"Per-arm sizes differ between state (left {len(s_left.indices)}, right {len(s_right.indices)}) and "
            f"action (left {len(a_left.indices)}, right {len(a_right.indices)}). {INDEX_HINT}."
        )
    return BimanualLayout(
        left_wrist_key=left_cam,
        right_wrist_key=right_cam,
        left_depth_key=left_depth,
        right_depth_key=right_depth,
        other_camera_keys=others,
        state_key=ov.state_key,
        action_key=ov.action_key,
        state_left=s_left,
        state_right=s_right,
        action_left=a_left,
        action_right=a_right,
        joint_source=s_source,
        camera_source=cam_source,
    )
