"""Camera-perturbation sampling and action relabelling (paper Sec. III-C and III-D; issue 3 items 5, 6)."""

from .config import ROTATION_BOUNDS, PerturbConfig

__all__ = ["ROTATION_BOUNDS", "PerturbConfig"]
