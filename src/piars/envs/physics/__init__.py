"""Physics engines behind one interface (`piars.envs.physics.world.PhysicsWorld`).

``engine="mujoco"`` (the default of the presets and the benchmarks: several times faster per
core) or ``engine="pybullet"`` (the paper's engine). Each engine module is imported only when a
world of that engine is made.
"""

from __future__ import annotations

from piars.envs.physics.mujoco_gl import prefer_headless_gl
from piars.envs.physics.settings import PhysicsSettings
from piars.envs.physics.world import DepthView, MotorCommand, PhysicsWorld
from piars.errors import ConfigError

# Every engine module sits in this package, so this runs before mujoco is first imported.
prefer_headless_gl()

ENGINES = ("mujoco", "pybullet")
DEFAULT_ENGINE = "mujoco"

__all__ = ["DEFAULT_ENGINE", "ENGINES", "DepthView", "MotorCommand", "PhysicsWorld",
           "check_engine", "make_world"]


def check_engine(engine: object) -> str:
    """The engine name, or a one-line ConfigError naming the allowed ones."""
    if engine not in ENGINES:
        raise ConfigError(f"engine: must be one of {', '.join(repr(e) for e in ENGINES)}, "
                          f"got {engine!r}")
    return str(engine)


def make_world(engine: str, physics: PhysicsSettings, lores_visuals: bool = True
               ) -> PhysicsWorld:
    check_engine(engine)
    physics = physics.for_engine(engine)
    if engine == "mujoco":
        # Local imports: each engine loads only when it is used.
        from piars.envs.physics.mujoco_world import MuJoCoWorld

        return MuJoCoWorld(physics, lores_visuals=lores_visuals)
    # Local import: PyBullet loads only when a PyBullet world is made.
    from piars.envs.physics.pybullet_world import PyBulletWorld

    return PyBulletWorld(physics, lores_visuals=lores_visuals)
