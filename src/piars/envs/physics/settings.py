"""Simulator settings shared by both engines."""

from __future__ import annotations

from dataclasses import dataclass

from piars.errors import ConfigError

FRICTION_CONES = (None, "pyramid", "cone")


@dataclass(frozen=True)
class PhysicsSettings:
    """Simulator settings, defaults chosen by measurement (docs/ROBOT_AND_CONTROLLER.md)."""

    time_step_s: float = 0.001
    solver_iterations: int = 20
    self_collision: bool = False
    # "pyramid", "cone", or None for the engine's default: MuJoCo's elliptic cone (the Coulomb
    # cone, at the pyramid's cost, and the oracle crosses 50 of 50 stone courses with it against
    # 47 with MuJoCo's pyramid), Bullet's pyramid (about 30 % faster stepping than its cone; the
    # reference also turned the cone off). Measurements in docs/TASKS.md.
    friction_cone: str | None = None
    gravity_mps2: float = 9.81
    foot_friction: float = 1.0
    # The URDF's 0.1 lets each stance toe resist up to 0.1 m x its normal force (~10 N m) of
    # spin, which locks the body's yaw in a trot; a rubber foot with a ~1 cm patch resists ~1 N m.
    foot_spinning_friction: float = 0.01

    def __post_init__(self) -> None:
        if self.friction_cone not in FRICTION_CONES:
            raise ConfigError(f"physics.friction_cone must be one of "
                              f"{', '.join(map(str, FRICTION_CONES))}, got {self.friction_cone!r}")
        if not 0.0002 <= self.time_step_s <= 0.005:
            raise ConfigError(
                f"physics.time_step_s must be in [0.0002, 0.005], got {self.time_step_s}")
        if not 1 <= self.solver_iterations <= 500:
            raise ConfigError(
                f"physics.solver_iterations must be in [1, 500], got {self.solver_iterations}")
        if not self.gravity_mps2 > 0:
            raise ConfigError(f"physics.gravity_mps2 must be > 0, got {self.gravity_mps2}")
        if not self.foot_friction > 0:
            raise ConfigError(f"physics.foot_friction must be > 0, got {self.foot_friction}")
