"""Offscreen OpenGL for the demo video (SPEC Sec. 1, job 3): MuJoCo's headless backend and why it may be missing.

MuJoCo picks its OpenGL backend from the environment variable `MUJOCO_GL` once, when `mujoco`
is first imported: `egl` (headless, GPU or Mesa) or `osmesa` (software) render without a
display; the default (`glfw`) needs one. `prefer_headless` must therefore run before anything
imports mujoco; `unavailable_reason` then tries a tiny renderer in this process and says, in
words a user can act on, why there is no picture.
"""

from __future__ import annotations

import os
import sys
import warnings

HEADLESS_BACKEND = "egl"
INSTALL_HINT = ("install an OpenGL backend for offscreen rendering (Debian/Ubuntu: "
                "sudo apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl")
_PROBE_XML = "<mujoco><worldbody><geom type='box' size='0.1 0.1 0.1'/></worldbody></mujoco>"


def prefer_headless() -> None:
    """Use EGL when `MUJOCO_GL` is unset; effective only before mujoco is first imported."""
    if "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = HEADLESS_BACKEND


def unavailable_reason() -> str | None:
    """None if this process can render offscreen; otherwise why not and how to fix it."""
    import mujoco

    backend = os.environ.get("MUJOCO_GL", "")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw warns before it fails; the exception says enough
            with mujoco.Renderer(mujoco.MjModel.from_xml_string(_PROBE_XML), 16, 16) as renderer:
                renderer.render()
    except Exception as exc:  # each backend fails with its own exception type (ImportError, FatalError, ...)
        setting = f"MUJOCO_GL={backend}" if backend else "MUJOCO_GL unset (MuJoCo then needs a display)"
        return f"no OpenGL backend ({setting}: {type(exc).__name__}: {exc}); {INSTALL_HINT}"
    return None
