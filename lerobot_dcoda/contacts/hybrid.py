"""The default detector: proprioceptive gripper-holding OR depth at the gripper boundary.

Chosen by measurement (``benchmarks/contacts.py``, ``benchmarks/results/contacts.json``): the
gripper-holding cue is exact for grasps (the fingers stall short of full closure) and needs no
images, the depth-boundary test catches open-fingered squeezes and side contacts the gripper cue
cannot see. Without depth the image half falls back to the paper's SSIM test.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from .base import ContactInputs, ContactMethod, ContactResult, register_method
from .depth import DepthBoundaryContacts
from .proprio import ProprioContacts
from .ssim import SSIMContacts


@register_method("hybrid")
@dataclass
class HybridContacts(ContactMethod):
    """OR of :class:`ProprioContacts` and :class:`DepthBoundaryContacts` (SSIM when there is no depth)."""

    proprio_params: dict = field(default_factory=dict)
    depth_params: dict = field(default_factory=dict)
    ssim_params: dict = field(default_factory=dict)
    use_ssim_without_depth: bool = False

    needs = frozenset({"state", "action"})

    def __post_init__(self) -> None:
        self.proprio = ProprioContacts(**self.proprio_params)
        self.vision: ContactMethod | None = None

    def _vision_for(self, episode: ContactInputs) -> ContactMethod | None:
        if self.vision is None:
            if episode.depth is not None:
                self.vision = DepthBoundaryContacts(**self.depth_params)
            elif episode.rgb is not None and self.use_ssim_without_depth:
                self.vision = SSIMContacts(**self.ssim_params)
        return self.vision

    def fit(self, episodes: Sequence[ContactInputs]) -> HybridContacts:
        self.proprio.fit(episodes)
        vision = self._vision_for(episodes[0]) if episodes else None
        if vision is not None:
            vision.fit(episodes)
        return self

    def detect(self, episode: ContactInputs) -> ContactResult:
        prop = self.proprio.detect(episode)
        vision = self._vision_for(episode)
        if vision is None:
            return ContactResult(prop.per_arm, self.name, prop.score, {"proprio": prop.per_arm})
        vis = vision.detect(episode)
        flags = prop.per_arm | vis.per_arm
        return ContactResult(flags, self.name, vis.score, {"proprio": prop.per_arm, vision.name: vis.per_arm})
