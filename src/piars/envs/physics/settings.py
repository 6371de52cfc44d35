"""Simulator settings shared by both engines."""

from __future__ import annotations

from dataclasses import dataclass, replace

from piars.errors import ConfigError

FRICTION_CONES = (None, "pyramid", "cone")
# Each engine's physics step when `PhysicsSettings.time_step_s` is None. PyBullet: 1 ms, the
# reference's step. MuJoCo: 1 ms too; at 2 ms (the step of MuJoCo's own quadruped models) the
# oracle crossed 47 of 50 stone courses where 1 ms crosses 50 (docs/TASKS.md), so the cheaper
# step waits for a measured speed gain that pays for that. The controller's periods are in
# seconds, so they mean the same at any step.
ENGINE_TIME_STEP_S = {"mujoco": 0.001, "pybullet": 0.001}


def whole_steps(period_s: float, step_s: float) -> int | None:
    """period_s / step_s when it is a whole number >= 1 (to 1e-6), else None: how many physics
    steps a period (a controller update, an MPC solve, a policy step) spans."""
    ratio = period_s / step_s
    steps = round(ratio)
    return steps if steps >= 1 and abs(ratio - steps) < 1e-6 else None


@dataclass(frozen=True)
class PhysicsSettings:
    """Simulator settings, defaults chosen by measurement (docs/ROBOT_AND_CONTROLLER.md)."""

    # None: the engine's (ENGINE_TIME_STEP_S); `for_engine` fills it in.
    time_step_s: float | None = None
    solver_iterations: int = 20
    self_collision: bool = False
    # "pyramid", "cone", or None for the engine's default: MuJoCo's elliptic cone (the Coulomb
    # cone, at the pyramid's cost, and the oracle crosses 50 of 50 stone courses with it against
    # 47 with MuJoCo's pyramid), Bullet's pyramid (about 30 % faster stepping than its cone; the
    # reference also turned the cone off). Measurements in docs/TASKS.md.
    friction_cone: str | None = None
    gravity_mps2: float = 9.81
    foot_friction: float = 1.0
    # PyBullet only (MuJoCo's toes have condim 3, sliding friction alone: see mujoco_model).
    # The URDF's 0.1 lets each stance toe resist up to 0.1 m x its normal force (~10 N m) of
    # spin, which locks the body's yaw in a trot; a rubber foot with a ~1 cm patch resists ~1 N m.
    foot_spinning_friction: float = 0.01

    def __post_init__(self) -> None:
        if self.friction_cone not in FRICTION_CONES:
            raise ConfigError(f"physics.friction_cone must be one of "
                              f"{', '.join(map(str, FRICTION_CONES))}, got {self.friction_cone!r}")
        if self.time_step_s is not None and not 0.0002 <= self.time_step_s <= 0.005:
            raise ConfigError(
                f"physics.time_step_s must be in [0.0002, 0.005], got {self.time_step_s}")
        if not 1 <= self.solver_iterations <= 500:
            raise ConfigError(
                f"physics.solver_iterations must be in [1, 500], got {self.solver_iterations}")
        if not self.gravity_mps2 > 0:
            raise ConfigError(f"physics.gravity_mps2 must be > 0, got {self.gravity_mps2}")
        if not self.foot_friction > 0:
            raise ConfigError(f"physics.foot_friction must be > 0, got {self.foot_friction}")

    def for_engine(self, engine: str) -> PhysicsSettings:
        """These settings with the engine's time step filled in where it is None."""
        if self.time_step_s is not None:
            return self
        if engine not in ENGINE_TIME_STEP_S:
            raise ConfigError(f"engine must be one of {', '.join(ENGINE_TIME_STEP_S)}, "
                              f"got {engine!r}")
        return replace(self, time_step_s=ENGINE_TIME_STEP_S[engine])
