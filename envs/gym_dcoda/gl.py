"""Pick a headless OpenGL backend before MuJoCo is imported.

Why: MuJoCo reads ``MUJOCO_GL`` once, at import time. EGL (Mesa llvmpipe on CPU-only
machines, the GPU driver elsewhere) is the fastest headless option; OSMesa is the
fallback. Users can still force either by exporting ``MUJOCO_GL`` themselves.
"""

from __future__ import annotations

import os

_HINT = (
    "No working headless OpenGL backend for MuJoCo rendering (MUJOCO_GL={backend!r}). "
    "Install EGL (Debian/Ubuntu: `apt install libegl1 libgl1-mesa-dri`) or OSMesa "
    "(`apt install libosmesa6`), then retry; or export MUJOCO_GL=osmesa / egl to force one."
)

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "egl":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


class RenderBackendError(RuntimeError):
    """Raised when neither EGL nor OSMesa can create a rendering context."""


def make_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer``; on EGL failure say exactly what to install instead of a GL traceback."""
    import mujoco

    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # the GL stacks raise many unrelated types
        raise RenderBackendError(_HINT.format(backend=os.environ.get("MUJOCO_GL"))) from err
