"""MuJoCo import and headless rendering, with install hints instead of tracebacks.

``mujoco`` is imported here only, and only when a simulator is built, so that
``import looming`` (and ``import looming.sim``) never loads it.
"""

from __future__ import annotations

import os
from typing import Any

from ..core.results import LoomingError

__all__ = ["load_mujoco", "make_renderer", "DEBIAN_PACKAGES", "BackendError"]

DEBIAN_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri"


class BackendError(LoomingError):
    """MuJoCo or its headless rendering backend is missing."""


def load_mujoco() -> Any:
    """Import ``mujoco`` with ``MUJOCO_GL=egl`` unless the user chose another backend."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    try:
        import mujoco
    except ImportError as exc:
        raise BackendError(f"the simulator needs MuJoCo: pip install 'looming[sim]' ({exc})") from None
    except Exception as exc:  # an OpenGL platform that cannot load at import
        raise BackendError(
            f"cannot load MuJoCo with MUJOCO_GL={os.environ['MUJOCO_GL']} ({exc}); "
            f"install the Debian packages {DEBIAN_PACKAGES} (sudo apt-get install {DEBIAN_PACKAGES})"
        ) from None
    return mujoco


def make_renderer(model: Any, height_px: int, width_px: int) -> Any:
    """A ``mujoco.Renderer``; a missing EGL/OSMesa stack becomes one clear error."""
    mujoco = load_mujoco()
    try:
        return mujoco.Renderer(model, height=height_px, width=width_px)
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise BackendError(
            f"no headless OpenGL for MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL')}: {first}); "
            f"install the Debian packages {DEBIAN_PACKAGES} (sudo apt-get install {DEBIAN_PACKAGES})"
        ) from None
