"""The OpenGL backend MuJoCo renders with, chosen before `mujoco` is first imported.

MuJoCo fixes its backend (``MUJOCO_GL``) when the `mujoco` package is imported; its default,
GLFW, needs a display and aborts the process without one. So `piars.envs.physics`, the package
of every engine module, calls `prefer_headless_gl` when it is first imported (when a world is
made, not at `import piars`): it picks EGL only when the user chose no backend and there is no
display, and changes nothing otherwise.
"""

from __future__ import annotations

import os


def prefer_headless_gl() -> None:
    """Set ``MUJOCO_GL=egl`` if it is unset and no X or Wayland display is available."""
    if "MUJOCO_GL" in os.environ:
        return
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    os.environ["MUJOCO_GL"] = "egl"


def headless_gl_problem(loaded_backend: str) -> str | None:
    """Why MuJoCo cannot render in this process, or None if it can. ``loaded_backend`` is the
    module of `mujoco.GLContext`, the backend MuJoCo fixed when it was imported: without a
    display only EGL and OSMesa work (GLFW would abort the process, not raise)."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    name = loaded_backend.rsplit(".", 1)[-1]
    if name in ("egl", "osmesa"):
        return None
    return (f"MuJoCo videos need MUJOCO_GL=egl or osmesa without a display, but mujoco was "
            f"imported with the {name or 'no'} OpenGL backend (MUJOCO_GL is "
            f"{os.environ.get('MUJOCO_GL')!r} now): set MUJOCO_GL=egl before anything imports "
            f"mujoco")
