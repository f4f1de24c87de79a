"""Pick a headless OpenGL backend for MuJoCo: EGL by default, OSMesa as the fallback.

Why: MuJoCo picks its GL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported and
defaults to GLFW, which needs a display. We set EGL (Mesa llvmpipe on CPU-only machines,
the GPU driver elsewhere) unless the user chose a backend; if ``mujoco`` was imported
before us without ``MUJOCO_GL``, its GL-context module is reloaded so the choice applies.
If EGL cannot create a context we retry with OSMesa once, then fail with one message that
says what to install.
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
import sys

_HINT = (
    "No working headless OpenGL backend for MuJoCo rendering (tried MUJOCO_GL={tried}). "
    "Install EGL (Debian/Ubuntu: `apt install libegl1 libgl1-mesa-dri`) or OSMesa "
    "(`apt install libosmesa6`), then retry; export MUJOCO_GL=egl or osmesa to force one."
)


class RenderBackendError(RuntimeError):
    """Raised when neither EGL nor OSMesa can create a rendering context."""


def _has(lib: str) -> bool:
    return ctypes.util.find_library(lib) is not None


_USER_CHOSE = "MUJOCO_GL" in os.environ
if not _USER_CHOSE:
    os.environ["MUJOCO_GL"] = "osmesa" if not _has("EGL") and _has("OSMesa") else "egl"
if os.environ["MUJOCO_GL"] == "osmesa" and not _has("OSMesa"):
    # MuJoCo would die inside PyOpenGL with an AttributeError at import time: say what is missing instead.
    raise RenderBackendError(_HINT.format(tried="osmesa (libOSMesa not found)"))
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
# Mesa's llvmpipe rasterises 128 px views with one thread as fast as with two, and faster when the
# other core is busy (video encoding, a second env, torch): measured 23.8 vs 21.0 steps/s under load
# (benchmarks/render_speed.py). Users can still export LP_NUM_THREADS.
os.environ.setdefault("LP_NUM_THREADS", "1")

_GL_MODULE = "mujoco.rendering.classic.gl_context"
if not _USER_CHOSE and _GL_MODULE in sys.modules:
    importlib.reload(sys.modules[_GL_MODULE])


def _switch_backend(name: str) -> None:
    os.environ["MUJOCO_GL"] = name
    os.environ["PYOPENGL_PLATFORM"] = name
    importlib.reload(importlib.import_module(_GL_MODULE))


def make_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer``; EGL first, then OSMesa, then a clear error instead of a GL traceback."""
    import mujoco

    tried = [os.environ.get("MUJOCO_GL", "")]
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as first:  # the GL stacks raise many unrelated types
        if _USER_CHOSE or tried[0] != "egl" or not _has("OSMesa"):
            raise RenderBackendError(_HINT.format(tried=tried[0])) from first
        try:
            _switch_backend("osmesa")
            renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as second:
            _switch_backend("egl")
            raise RenderBackendError(_HINT.format(tried="egl, then osmesa")) from second
        print("gym_dcoda: EGL unavailable, rendering with OSMesa (slower).", file=sys.stderr)
        return renderer
