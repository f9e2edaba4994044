"""Offscreen OpenGL for the demo video (SPEC Sec. 1, job 3): MuJoCo's headless backend and why it may be missing.

MuJoCo picks its OpenGL backend from the environment variable `MUJOCO_GL` once, when `mujoco`
is first imported: `egl` (headless, GPU or Mesa) or `osmesa` (software) render without a
display; the default (`glfw`) needs one. A backend whose system library is missing does not
just fail to render: `import mujoco` itself raises. So `prefer_headless`, run before anything
imports mujoco, tries the wanted backend (MUJOCO_GL, or EGL when unset) in a subprocess and
keeps it only if mujoco imports with it; `unavailable_reason` then tries a tiny renderer in
this process and says, in words a user can act on, why there is no picture.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

HEADLESS_BACKEND = "egl"
INSTALL_HINT = ("install an OpenGL backend for offscreen rendering (Debian/Ubuntu: "
                "sudo apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl")
_PROBE_XML = "<mujoco><worldbody><geom type='box' size='0.1 0.1 0.1'/></worldbody></mujoco>"
_IMPORT_TIMEOUT_S = 60.0
_dropped: str | None = None  # a MUJOCO_GL setting removed because mujoco could not be imported with it


def prefer_headless() -> None:
    """Before mujoco is first imported: use MUJOCO_GL (EGL when unset) if mujoco imports with it,
    otherwise remove it so that everything but rendering still works. No effect afterwards."""
    global _dropped
    if "mujoco" in sys.modules:
        return
    wanted = os.environ.get("MUJOCO_GL") or HEADLESS_BACKEND
    probe = subprocess.run([sys.executable, "-c", "import mujoco"], env={**os.environ, "MUJOCO_GL": wanted},
                           capture_output=True, text=True, timeout=_IMPORT_TIMEOUT_S)
    if probe.returncode == 0:
        os.environ["MUJOCO_GL"] = wanted
        return
    if "MUJOCO_GL" in os.environ:
        last = (probe.stderr.strip().splitlines() or ["no message"])[-1]
        _dropped = f"MUJOCO_GL={wanted} was ignored: mujoco cannot be imported with it ({last})"
        del os.environ["MUJOCO_GL"]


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
        setting = f"with MUJOCO_GL={backend}" if backend else "with MUJOCO_GL unset MuJoCo needs a display"
        dropped = f"{_dropped}; " if _dropped else ""
        return f"no OpenGL backend: {dropped}{setting} ({type(exc).__name__}: {exc}); {INSTALL_HINT}"
    return None
