"""Dynamics randomisation: ranges, and a seeded sampler that draws one set per episode.

Each field is a (low, high) range of a uniform draw; `DynamicsRandomization.off()` gives the
nominal robot. Defaults are moderate ranges of the kind sim-to-real work on the Laikago uses:
the learned policy must cope with them, the MPC (which keeps the nominal mass and inertia) must
too.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from piars.errors import ConfigError


@dataclass(frozen=True)
class DynamicsRandomization:
    base_mass_scale: tuple[float, float] = (0.9, 1.1)
    leg_mass_scale: tuple[float, float] = (0.9, 1.1)
    inertia_scale: tuple[float, float] = (0.8, 1.2)
    foot_friction: tuple[float, float] = (0.6, 1.2)
    motor_strength: tuple[float, float] = (0.9, 1.1)  # per motor, multiplies the torque
    motor_gain_scale: tuple[float, float] = (0.9, 1.1)  # scales kp and kd together
    latency_s: tuple[float, float] = (0.0, 0.003)
    sensor_noise_scale: tuple[float, float] = (0.5, 1.5)

    def __post_init__(self) -> None:
        for f in fields(self):
            low, high = getattr(self, f.name)
            if not (np.isfinite(low) and np.isfinite(high) and 0 <= low <= high):
                raise ConfigError(
                    f"randomization.{f.name} must be a (low, high) range with 0 <= low <= high, "
                    f"got {(low, high)}")
        if self.latency_s[1] > 0.05:
            raise ConfigError(f"randomization.latency_s must be within [0, 0.05], got "
                              f"{self.latency_s}")

    @classmethod
    def off(cls) -> DynamicsRandomization:
        return cls((1, 1), (1, 1), (1, 1), (1, 1), (1, 1), (1, 1), (0, 0), (1, 1))

    def sample(self, rng: np.random.Generator) -> DynamicsSample:
        def u(r, size=None):
            return rng.uniform(r[0], r[1], size)

        return DynamicsSample(
            base_mass_scale=float(u(self.base_mass_scale)),
            leg_mass_scale=float(u(self.leg_mass_scale)),
            inertia_scale=float(u(self.inertia_scale)),
            foot_friction=float(u(self.foot_friction)),
            motor_strength=u(self.motor_strength, 12),
            motor_gain_scale=float(u(self.motor_gain_scale)),
            latency_s=float(u(self.latency_s)),
            sensor_noise_scale=float(u(self.sensor_noise_scale)),
        )


@dataclass(frozen=True)
class DynamicsSample:
    base_mass_scale: float = 1.0
    leg_mass_scale: float = 1.0
    inertia_scale: float = 1.0
    foot_friction: float = 1.0
    motor_strength: np.ndarray | None = None
    motor_gain_scale: float = 1.0
    latency_s: float = 0.0
    sensor_noise_scale: float = 1.0
