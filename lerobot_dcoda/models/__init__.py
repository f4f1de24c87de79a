"""The learned part of D-CODA's stage (i): wrist autoencoder, joint two-arm denoiser, sampler, training.

Models follow diffusers' split: networks (:mod:`.autoencoder`, :mod:`.denoiser`) apart from the noise
schedule, bundled in a :class:`~.pipeline.SynthesisModel` directory with ``save_pretrained`` /
``from_pretrained``. The synthesizers ``dcoda`` and ``dmd`` (:mod:`lerobot_dcoda.synthesis.learned`) use it.
"""

from .autoencoder import WristAutoencoder
from .denoiser import DCodaDenoiser
from .pipeline import ModelInfo, ModelMismatchError, SynthesisModel, resolve_model_path

__all__ = [
    "DCodaDenoiser",
    "ModelInfo",
    "ModelMismatchError",
    "SynthesisModel",
    "WristAutoencoder",
    "resolve_model_path",
]
