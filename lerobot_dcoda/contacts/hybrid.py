"""The default detector: one cue per gripper situation, chosen by measurement (``benchmarks/contacts.py``).

Per frame and arm, OR of:

* **holding** (proprioception, :mod:`.proprio`): the gripper is commanded closed and stalled short of
  full closure. Exact for grasps (lift tray, rope) and needs no images.
* **depth boundary** (:class:`~.depth.DepthBoundaryContacts`): the scene continues the gripper's
  depth across its silhouette. Catches open-fingered squeezes and side contacts (lift ball, lift
  drawer) and fingertip presses (push buttons). A cue that fires on nearly every frame of a
  gripper-opening bin over the whole dataset (more than ``max_fire``) says nothing about contact
  there (an object always next to the gripper, or a poor mask) and is switched off for that bin.
* **co-motion** (:class:`~.depth.CoMotionContacts`), only while the gripper is closed and empty
  (commanded closed, fully closed): the fingers are being used as a pusher, the contact itself is
  hidden behind them, and a pushed object shows up as static next to a moving gripper (push box,
  push block). A push chatters: the object shifts against the fingers, for a frame or a few the
  depth next to the gripper is not static enough (measured on the gap frames: static fraction
  0.5-0.8, under ``min_static``) and the cue drops out mid-push while the contact goes on, hidden
  behind the gripper. So gaps of at most ``comotion_fill_gap`` frames between two co-motion
  detections are filled. Non-causal (it looks at the frame after the gap), which is fine: contacts
  are decided offline, per recorded episode. 0 turns it off. Chosen on the benchmark's training
  episodes: every interior co-motion gap there lies in contact, the longest 5 frames; per-arm F1 push
  box 0.81 (no filling) -> 0.87 (2) -> 0.94 (4) -> 0.96 (5 to 16, flat), push block 0.95 -> 0.96,
  the other tasks unchanged. 6 is the longest seen plus one frame; longer risks joining stray detections
  to a push (push block's seed-1 episode, fitted alone, has two on the approach, 7 and 17 frames apart).
  Longer dropouts happen too, on other CPUs' recordings of the same seeds (an AMD EPYC host: push box's
  cue dropped out for 10 and 11 frames late in a push, static fraction 0.53-0.69), so a gap of up to
  ``comotion_bridge_gap`` frames is also filled once the push is established: after at least
  ``comotion_min_push`` co-motion frames (short fills included). The stray approach detections are single
  frames, so they never qualify; an established push that drops out for under a second while the gripper
  stays closed and empty is chatter, not a release and a new contact. 0 turns the bridge off.

Without depth the image cues are skipped (the paper's SSIM test measured far worse, see
``benchmarks/results/contacts.json``; ``use_ssim_without_depth=True`` adds it anyway).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .base import ARMS, ContactInputs, ContactMethod, ContactResult, register_method
from .depth import CoMotionContacts, DepthBoundaryContacts
from .proprio import ProprioContacts
from .ssim import SSIMContacts
from .temporal import fill_gaps


@register_method("hybrid")
@dataclass
class HybridContacts(ContactMethod):
    """Holding OR depth boundary OR (closed-and-empty gripper AND co-motion); see the module docstring."""

    proprio_params: dict = field(default_factory=dict)
    depth_params: dict = field(default_factory=dict)
    comotion_params: dict = field(default_factory=dict)
    ssim_params: dict = field(default_factory=dict)
    max_fire: float = 0.8
    use_comotion: bool = True
    comotion_fill_gap: int = 6
    comotion_bridge_gap: int = 16
    comotion_min_push: int = 5
    use_ssim_without_depth: bool = False

    needs = frozenset({"state", "action"})

    def __post_init__(self) -> None:
        self.proprio = ProprioContacts(**self.proprio_params)
        self.boundary = DepthBoundaryContacts(**self.depth_params)
        self.comotion = CoMotionContacts(**self.comotion_params)
        self.ssim = SSIMContacts(**self.ssim_params)
        # per arm: which gripper-opening bins the depth-boundary cue is trusted in
        self.boundary_ok: dict[str, np.ndarray] = {}

    def fit(self, episodes: Sequence[ContactInputs]) -> HybridContacts:
        self.proprio.fit(episodes)
        with_depth = [ep for ep in episodes if ep.depth is not None]
        if with_depth:
            self.boundary.fit(with_depth)
            self.comotion.masks = self.boundary.masks
            assert self.boundary.masks is not None
            n_bins = len(self.boundary.masks.bin_edges) - 1
            fired = {arm: np.zeros(n_bins) for arm in ARMS}
            total = {arm: np.zeros(n_bins) for arm in ARMS}
            for ep in with_depth:
                res = self.boundary.detect(ep)
                for a, arm in enumerate(ARMS):
                    bins = self.boundary.masks.bin_of(ep.gripper(arm), len(ep))
                    np.add.at(fired[arm], bins, res.per_arm[:, a])
                    np.add.at(total[arm], bins, 1)
            self.boundary_ok = {arm: fired[arm] <= self.max_fire * np.maximum(total[arm], 1) for arm in ARMS}
        elif self.use_ssim_without_depth and episodes and episodes[0].rgb is not None:
            self.ssim.fit(episodes)
        return self

    def detect(self, episode: ContactInputs) -> ContactResult:
        prop = self.proprio.detect(episode)
        holding = prop.info["gripper_holding"]
        flags = prop.per_arm.copy()
        info: dict = {"proprio": prop.per_arm}
        score = prop.score
        if episode.depth is not None:
            if self.boundary.masks is None:
                self.fit([episode])
            assert self.boundary.masks is not None
            bnd = self.boundary.detect(episode)
            n = len(episode)
            for a, arm in enumerate(ARMS):
                ok = self.boundary_ok.get(arm)
                if ok is not None:
                    bnd.per_arm[:, a] &= ok[self.boundary.masks.bin_of(episode.gripper(arm), n)]
            flags |= bnd.per_arm
            info["depth_boundary"] = bnd.per_arm
            score = bnd.score
            if self.use_comotion:
                co = self.comotion.detect(episode)
                empty = np.zeros_like(holding)
                for a, arm in enumerate(ARMS):
                    g, cmd = episode.gripper(arm), episode.gripper(arm, "action")
                    if g is not None and cmd is not None:
                        closed = cmd > self.proprio.closed_command
                        empty[:, a] = closed & (g >= self.proprio.hold_below) & ~holding[:, a]
                pushing = co.per_arm & empty
                for a in range(pushing.shape[1]):
                    short = fill_gaps(pushing[:, a], self.comotion_fill_gap)
                    bridged = fill_gaps(short, self.comotion_bridge_gap, self.comotion_min_push)
                    pushing[:, a] = short | (bridged & empty[:, a])  # a bridge never spans an opened gripper
                flags |= pushing
                info["comotion"] = pushing
        elif self.use_ssim_without_depth and episode.rgb is not None:
            if self.ssim.masks is None:
                self.ssim.fit([episode])
            vis = self.ssim.detect(episode)
            flags |= vis.per_arm
            info["ssim"] = vis.per_arm
        return ContactResult(flags, self.name, score, info)
