"""Contact decomposition of bimanual demonstrations (D-CODA §III-B): contact-rich vs contactless frames.

Public API::

    from lerobot_dcoda.contacts import detect_contacts, detect_dataset_contacts, available_methods

    result = detect_contacts(episode, method="hybrid")       # one episode (EpisodeData or ContactInputs)
    result.per_arm      # bool (T, 2), columns left, right
    result.combined     # bool (T,), contact-rich if either arm touches the object

    results = detect_dataset_contacts(source_dataset)       # {episode_index: ContactResult}, masks fitted once

Methods (``available_methods()``): ``proprio`` (state/action only), ``depth`` (the paper's depth
test), ``depth_boundary`` (depth continuity at the gripper silhouette), ``comotion`` (an object
static next to a moving gripper), ``ssim`` (the paper's RGB-only test), ``hybrid`` (the default:
gripper holding OR depth boundary OR co-motion of a closed empty gripper, see :mod:`.hybrid`) and
``sam2`` (needs SAM2 and a local checkpoint). Gripper masks come from the images (:mod:`.masks`),
never from downloaded weights.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from . import depth, hybrid, proprio, sam2_backend, ssim  # noqa: F401  (register the methods)
from .base import (
    ARMS,
    ArmIndices,
    ContactInputError,
    ContactInputs,
    ContactMethod,
    ContactResult,
    MissingDependencyError,
    available_methods,
    get_method,
    precision_recall_f1,
    register_method,
)
from .masks import GripperMasks, estimate_masks

#: chosen by measurement in benchmarks/contacts.py (see benchmarks/results/contacts.json)
DEFAULT_METHOD = "hybrid"


def _as_inputs(episode: Any, fps: float) -> ContactInputs:
    if isinstance(episode, ContactInputs):
        return episode
    if hasattr(episode, "layout") and hasattr(episode, "frames"):
        return ContactInputs.from_episode(episode, fps=fps)
    raise TypeError(f"Expected ContactInputs or a decoded EpisodeData, got {type(episode).__name__}.")


def detect_contacts(
    episode: Any,
    method: str | ContactMethod = DEFAULT_METHOD,
    *,
    fit_on: Sequence[Any] | None = None,
    fps: float = 10.0,
    **params: Any,
) -> ContactResult:
    """Per-frame, per-arm contact flags of one episode.

    ``episode``: a :class:`ContactInputs` or a decoded ``EpisodeData`` (``lerobot_dcoda.dataset.reader``).
    ``method``: a registered name or a ready (fitted) :class:`ContactMethod`; ``params`` override a
    named method's defaults. Image methods calibrate their gripper masks on ``fit_on`` (default: this
    episode alone; pass more episodes of the same dataset for steadier masks).
    """
    ep = _as_inputs(episode, fps)
    if isinstance(method, ContactMethod):
        if params:
            raise ValueError("Parameters apply to a method given by name, not to a method instance.")
        return method.detect(ep)
    m = get_method(method, **params)
    m.fit([_as_inputs(e, fps) for e in fit_on] if fit_on else [ep])
    return m.detect(ep)


def detect_dataset_contacts(
    source: Any,
    method: str | ContactMethod = DEFAULT_METHOD,
    *,
    episodes: Iterable[int] | None = None,
    **params: Any,
) -> dict[int, ContactResult]:
    """Contacts of every episode of a :class:`~lerobot_dcoda.dataset.reader.SourceDataset` (masks fitted once)."""
    idx = list(source.episode_indices if episodes is None else episodes)
    inputs = [ContactInputs.from_episode(source.read_episode(i), fps=float(source.fps)) for i in idx]
    m = method if isinstance(method, ContactMethod) else get_method(method, **params)
    m.fit(inputs)
    return {i: m.detect(ep) for i, ep in zip(idx, inputs, strict=True)}


__all__ = [
    "ARMS",
    "DEFAULT_METHOD",
    "ArmIndices",
    "ContactInputError",
    "ContactInputs",
    "ContactMethod",
    "ContactResult",
    "GripperMasks",
    "MissingDependencyError",
    "available_methods",
    "detect_contacts",
    "detect_dataset_contacts",
    "estimate_masks",
    "get_method",
    "precision_recall_f1",
    "register_method",
]
