"""The OpenGL backend for offscreen renders of the simulated hand, and whether rendering works here.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported. On Linux without a display
(no ``DISPLAY`` / ``WAYLAND_DISPLAY``) importing ``respilot.sim`` sets ``MUJOCO_GL=egl`` if it is unset (a value the
user chose is kept). If ``mujoco`` was imported earlier with no ``MUJOCO_GL`` on a headless machine (it then picked
GLFW, which needs a display), the first render switches MuJoCo's offscreen context class to EGL before any
context is made (a failed GLFW attempt would leave the process unable to make any context).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from respilot.errors import ConfigError

__all__ = ["rendering_available", "rendering_unavailable_reason"]

_HEADLESS = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
_GL_CHOSEN_BEFORE = bool(os.environ.get("MUJOCO_GL"))
_MUJOCO_IMPORTED_BEFORE = "mujoco" in sys.modules
if _HEADLESS:
    os.environ.setdefault("MUJOCO_GL", "egl")

_AVAILABLE: bool | None = None
_UNAVAILABLE_REASON = ""


def _mujoco() -> Any:
    from respilot.sim import require_mujoco

    mujoco = require_mujoco()
    _select_backend(mujoco)
    return mujoco


def _select_backend(mujoco: Any) -> None:
    """Use EGL where mujoco was imported before this module on a headless machine without ``MUJOCO_GL``."""
    if not (_HEADLESS and _MUJOCO_IMPORTED_BEFORE and not _GL_CHOSEN_BEFORE):
        return
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        return
    from mujoco import egl

    gl_context.GLContext = egl.GLContext


def rendering_available() -> bool:
    """True when MuJoCo imports and an offscreen OpenGL context can be made here (tried once, then cached).

    Callers fall back to stick figures when it is False; :func:`rendering_unavailable_reason` says why.
    """
    global _AVAILABLE, _UNAVAILABLE_REASON
    if _AVAILABLE is None:
        try:
            mujoco = _mujoco()
            model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
            renderer = mujoco.Renderer(model, 8, 8)
            try:
                data = mujoco.MjData(model)
                mujoco.mj_forward(model, data)
                renderer.update_scene(data)
                image = renderer.render()
            finally:
                renderer.close()
            _AVAILABLE = image.shape == (8, 8, 3)
            _UNAVAILABLE_REASON = "" if _AVAILABLE else f"a test render came back with shape {image.shape}"
        except Exception as error:  # ImportError, mujoco.FatalError, RuntimeError from the GL backends, ...
            _AVAILABLE = False
            _UNAVAILABLE_REASON = f"{type(error).__name__}: {error}".strip()
    return _AVAILABLE


def rendering_unavailable_reason() -> str:
    """Why :func:`rendering_available` is False ("" when it is True or was not asked yet)."""
    return _UNAVAILABLE_REASON


def _require_rendering() -> Any:
    if not rendering_available():
        raise ConfigError(
            "rendering the simulated hand needs MuJoCo with an offscreen OpenGL context "
            f"(headless: MUJOCO_GL=egl and an EGL driver): {_UNAVAILABLE_REASON}"
        )
    return _mujoco()
