"""Novel-view synthesizers behind one interface (issue 4 item 4): ``identity``, ``warp``, ``oracle``.

>>> from lerobot_dcoda.synthesis import SynthesisBatch, make_synthesizer
>>> out = make_synthesizer("warp")(SynthesisBatch(images, perturbations, intrinsics, depth=depth, ...))

The learned models (``dcoda``, ``dmd``) register themselves in the same registry when their modules load.
"""

from .base import (
    ARMS,
    Intrinsics,
    MissingDepthError,
    SimContext,
    SynthesisBatch,
    SynthesisInputError,
    SynthesisResult,
    Synthesizer,
    SynthesizerConfig,
    available_synthesizers,
    make_synthesizer,
    register_synthesizer,
)
from .identity import IdentityConfig, IdentitySynthesizer
from .masks import episode_gripper_masks, segmentation_gripper_masks
from .oracle import OracleConfig, OracleError, OracleSynthesizer, sim_context_from_relabel, sim_part_motion
from .warp import WarpConfig, WarpSynthesizer, warp_view

__all__ = [
    "ARMS",
    "IdentityConfig",
    "IdentitySynthesizer",
    "Intrinsics",
    "MissingDepthError",
    "OracleConfig",
    "OracleError",
    "OracleSynthesizer",
    "SimContext",
    "SynthesisBatch",
    "SynthesisInputError",
    "SynthesisResult",
    "Synthesizer",
    "SynthesizerConfig",
    "WarpConfig",
    "WarpSynthesizer",
    "available_synthesizers",
    "episode_gripper_masks",
    "make_synthesizer",
    "register_synthesizer",
    "segmentation_gripper_masks",
    "sim_context_from_relabel",
    "sim_part_motion",
    "warp_view",
]
