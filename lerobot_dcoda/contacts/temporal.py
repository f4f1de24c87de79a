"""Temporal clean-up of per-frame decisions: debouncing and hysteresis (shared by the detectors)."""

from __future__ import annotations

import numpy as np


def runs(flags: np.ndarray) -> list[tuple[int, int, bool]]:
    """``(start, stop, value)`` of each maximal run of equal values."""
    flags = np.asarray(flags, bool)
    if flags.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, flags.size]
    return [(int(s), int(e), bool(flags[s])) for s, e in zip(starts, stops, strict=True)]


def debounce(flags: np.ndarray, min_run: int) -> np.ndarray:
    """Flip interior runs shorter than ``min_run`` frames (single-frame flickers) to their neighbours' value."""
    out = np.asarray(flags, bool).copy()
    if min_run <= 1:
        return out
    for start, stop, _value in runs(out):
        if stop - start < min_run and start > 0 and stop < out.size:
            out[start:stop] = out[start - 1]
    return out


def fill_gaps(flags: np.ndarray, max_gap: int, min_before: int = 1) -> np.ndarray:
    """Set interior ``False`` runs of at most ``max_gap`` frames (a ``True`` run on both sides) to ``True``.

    ``min_before`` asks more of the ``True`` run before a gap: at least that many frames, counting what
    earlier fills joined to it, so that a long gap is bridged only after an established detection and
    never after an isolated flicker. Non-causal (a gap is only known to be one once the flag comes back):
    for offline, per-episode use. Unlike :func:`debounce` it never removes a ``True`` run, and it leaves
    leading and trailing gaps alone.
    """
    out = np.asarray(flags, bool).copy()
    if max_gap <= 0:
        return out
    before = 0  # length of the True run ending where the current run starts (fills included)
    for start, stop, value in runs(out):
        if value:
            before += stop - start
        elif stop - start <= max_gap and start > 0 and stop < out.size and before >= min_before:
            out[start:stop] = True
            before += stop - start
        else:
            before = 0
    return out


def hysteresis(score: np.ndarray, on: float, off: float) -> np.ndarray:
    """``score > on`` switches contact on, it stays on until ``score < off`` (``off <= on``)."""
    if off > on:
        raise ValueError(f"hysteresis needs off <= on, got on={on}, off={off}.")
    out = np.zeros(len(score), bool)
    state = False
    for t, s in enumerate(np.asarray(score, float)):
        state = s > on if not state else s >= off
        out[t] = state
    return out
