"""A fixed-rate control loop: read sensors, compute the command, send it, wait for the next tick.

The loop keeps its period on an absolute schedule (tick k at start + k * period), so jitter in
one step does not shift the later ones. A step that ends after the next tick is an overrun: the
next step starts at once and the schedule restarts from there (the loop never runs faster than
the period to catch up, which would feed the controller commands at the wrong rate).
``realtime=False`` runs the steps back to back, for simulators and log replays that keep their
own time.

Timing statistics (`LoopStats`): per-step compute time (sensor read to command sent, and the
policy alone), the period actually achieved, and the overrun count.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from piars.deploy.robot import Robot, SensorReading
from piars.errors import ConfigError

Policy = Callable[[SensorReading], np.ndarray]


def _summary_ms(values_s: list[float]) -> dict[str, float]:
    if not values_s:
        return {"mean": float("nan"), "p50": float("nan"), "p99": float("nan"),
                "max": float("nan")}
    v = np.asarray(values_s) * 1e3
    return {"mean": float(v.mean()), "p50": float(np.percentile(v, 50)),
            "p99": float(np.percentile(v, 99)), "max": float(v.max())}


@dataclass
class LoopStats:
    steps: int
    overruns: int            # steps whose work took longer than the period
    rate_hz: float
    step_ms: dict[str, float]     # read + policy + send
    policy_ms: dict[str, float]   # the policy call alone
    period_ms: dict[str, float]   # tick to tick, as achieved (realtime loops)
    stopped_by: str

    def as_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        rows = [("step (read+policy+send)", self.step_ms), ("policy", self.policy_ms),
                ("period", self.period_ms)]
        lines = [f"{self.steps} steps at {self.rate_hz:g} Hz, {self.overruns} overruns, "
                 f"stopped by {self.stopped_by}",
                 f"{'ms':<24}{'mean':>9}{'p50':>9}{'p99':>9}{'max':>9}"]
        for name, s in rows:
            lines.append(f"{name:<24}{s['mean']:>9.3f}{s['p50']:>9.3f}{s['p99']:>9.3f}"
                         f"{s['max']:>9.3f}")
        return "\n".join(lines)


class ControlLoop:
    """Drive ``robot`` with ``policy`` at ``rate_hz`` (default: the robot's policy rate)."""

    def __init__(self, robot: Robot, policy: Policy, rate_hz: float | None = None,
                 realtime: bool = True, clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep,
                 on_step: Callable[[int, SensorReading, np.ndarray], None] | None = None
                 ) -> None:
        rate = 1.0 / robot.policy_dt_s if rate_hz is None else float(rate_hz)
        if not (rate > 0 and np.isfinite(rate)):
            raise ConfigError(f"rate_hz: must be a positive number, got {rate_hz}")
        self.robot = robot
        self.policy = policy
        self.rate_hz = rate
        self.period_s = 1.0 / rate
        self.realtime = realtime
        self.clock = clock
        self.sleep = sleep
        self.on_step = on_step

    def run(self, max_steps: int | None = None, duration_s: float | None = None,
            reset: bool = True) -> LoopStats:
        """Run until ``max_steps``, ``duration_s`` (loop clock), or the robot says stop.

        ``reset`` resets the robot (and the policy, if it has a ``reset``) first.
        """
        if max_steps is not None and max_steps < 0:
            raise ConfigError(f"max_steps: must be >= 0, got {max_steps}")
        reading = None
        if reset:
            reading = self.robot.reset()
            policy_reset = getattr(self.policy, "reset", None)
            if callable(policy_reset):  # forget frame stacks of an earlier run
                policy_reset()
        step_s: list[float] = []
        policy_s: list[float] = []
        period_s: list[float] = []
        overruns = 0
        start = self.clock()
        next_tick = start
        last_tick: float | None = None
        steps = 0
        stopped_by = "max_steps"
        while True:
            if max_steps is not None and steps >= max_steps:
                stopped_by = "max_steps"
                break
            reason = self.robot.stop_reason()
            if reason is not None:
                stopped_by = reason
                break
            if self.realtime:
                now = self.clock()
                if now < next_tick:
                    self.sleep(next_tick - now)
            tick = self.clock()
            if duration_s is not None and tick - start >= duration_s:
                stopped_by = "duration"
                break
            if last_tick is not None:
                period_s.append(tick - last_tick)
            last_tick = tick
            if reading is None:
                reading = self.robot.read_sensors()
            t_policy = self.clock()
            command = np.asarray(self.policy(reading), dtype=np.float32)
            t_sent = self.clock()
            self.robot.send_command(command)
            done = self.clock()
            policy_s.append(t_sent - t_policy)
            step_s.append(done - tick)
            if self.on_step is not None:
                self.on_step(steps, reading, command)
            steps += 1
            reading = None
            if self.realtime:
                next_tick += self.period_s
                if done > next_tick:
                    overruns += 1
                    next_tick = done  # start at once; the schedule restarts from here
            elif done - tick > self.period_s:
                overruns += 1
        return LoopStats(steps, overruns, self.rate_hz, _summary_ms(step_s),
                         _summary_ms(policy_s), _summary_ms(period_s), stopped_by)
