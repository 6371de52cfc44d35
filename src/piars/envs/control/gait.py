"""Periodic gait scheduler with contact-aware leg states (legs FR, FL, RR, RL).

Each leg runs the same cycle of period T = stance / duty, offset by its initial phase: the leg
is in stance while its cycle phase is below the duty factor and in swing after it. From
`contact_check_phase` of the current stance or swing on, the measured contacts refine the
scheduled state: a swinging foot that touches down becomes EARLY_CONTACT (and stays so for the
rest of that swing, so a bouncing foot does not flip back to the swing controller), a stance foot
without contact becomes LOST_CONTACT.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numba
import numpy as np

from piars.errors import ConfigError

NUM_LEGS = 4
# Times exactly on a phase boundary belong to the phase that starts there; without this guard
# float round-off (0.05 + 0.25 != 0.3) would decide.
_TIME_EPS_S = 1e-9
_PHASE_MAX = float(np.nextafter(1.0, 0.0))  # phases lie in [0, 1)


class LegState(enum.IntEnum):
    STANCE = 0
    SWING = 1
    EARLY_CONTACT = 2
    LOST_CONTACT = 3


_STANCE, _SWING, _EARLY, _LOST = (int(s) for s in LegState)


@dataclass(frozen=True)
class GaitParams:
    stance_duration_s: float
    duty_factor: float
    initial_phases: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.stance_duration_s) and self.stance_duration_s > 0.0):
            raise ConfigError(
                f"stance_duration_s must be a positive number, got {self.stance_duration_s!r}"
            )
        if not (0.0 < self.duty_factor < 1.0):
            raise ConfigError(f"duty_factor must lie in (0, 1), got {self.duty_factor!r}")
        if len(self.initial_phases) != NUM_LEGS or not all(
            0.0 <= p < 1.0 for p in self.initial_phases
        ):
            raise ConfigError(
                f"initial_phases must be 4 values in [0, 1), got {self.initial_phases!r}"
            )

    @property
    def cycle_duration_s(self) -> float:
        return self.stance_duration_s / self.duty_factor

    @property
    def swing_duration_s(self) -> float:
        return self.cycle_duration_s - self.stance_duration_s


TROT = GaitParams(0.3, 0.6, (0.0, 0.5, 0.5, 0.0))
WALK = GaitParams(0.75, 0.8, (0.25, 0.75, 0.5, 0.0))


class GaitScheduler:
    """Open-loop periodic schedule plus contact-aware refinement; `update` every control step."""

    def __init__(self, params: GaitParams, contact_check_phase: float = 0.4) -> None:
        if not (0.0 <= contact_check_phase <= 1.0):
            raise ConfigError(
                f"contact_check_phase must lie in [0, 1], got {contact_check_phase!r}"
            )
        self.params = params
        self.contact_check_phase = float(contact_check_phase)
        self.stance_duration_s = float(params.stance_duration_s)
        self.swing_duration_s = float(params.swing_duration_s)
        self._cycle_s = float(params.cycle_duration_s)
        self._offsets_s = np.asarray(params.initial_phases, dtype=np.float64) * self._cycle_s
        self.leg_states = np.zeros(NUM_LEGS, dtype=np.int64)
        self.desired_leg_states = np.zeros(NUM_LEGS, dtype=np.int64)
        self.normalized_phase = np.zeros(NUM_LEGS)
        self.lifted_off = np.zeros(NUM_LEGS, dtype=bool)
        self.time_s = 0.0
        self._early_latched = np.zeros(NUM_LEGS, dtype=bool)
        self.reset()

    def reset(self) -> None:
        """All legs in stance at time 0 (TROT and WALK start every leg in stance; a leg that a
        custom gait schedules in swing at 0 starts at stance phase 0 and lifts off at the first
        update)."""
        self.time_s = 0.0
        self.lifted_off[:] = False
        self._early_latched[:] = False
        self._schedule_at(0.0, self.desired_leg_states, self.normalized_phase)
        self.normalized_phase[self.desired_leg_states == LegState.SWING] = 0.0
        self.desired_leg_states[:] = LegState.STANCE
        self.leg_states[:] = LegState.STANCE

    def _schedule_at(self, time_s: float, states_out: np.ndarray, phase_out: np.ndarray) -> None:
        in_cycle_s = np.mod(time_s + _TIME_EPS_S + self._offsets_s, self._cycle_s)
        stance = in_cycle_s < self.stance_duration_s
        states_out[:] = np.where(stance, LegState.STANCE, LegState.SWING)
        phase_out[:] = np.where(
            stance,
            in_cycle_s / self.stance_duration_s,
            (in_cycle_s - self.stance_duration_s) / self.swing_duration_s,
        )
        np.clip(phase_out, 0.0, np.nextafter(1.0, 0.0), out=phase_out)

    def update(self, time_s: float, foot_contacts: np.ndarray) -> None:
        """Advance to `time_s` (seconds since reset) with the measured contacts (bool (4,))."""
        contacts = np.ascontiguousarray(
            np.asarray(foot_contacts, dtype=bool).reshape(NUM_LEGS))
        self.time_s = float(time_s)
        _update_legs(self.time_s + _TIME_EPS_S, self._offsets_s, self.stance_duration_s,
                     self.swing_duration_s, self._cycle_s, self.contact_check_phase, contacts,
                     self._early_latched, self.desired_leg_states, self.leg_states,
                     self.normalized_phase, self.lifted_off)

    def contact_schedule(self, horizon_steps: int, dt_s: float) -> np.ndarray:
        """Planned stance, bool (horizon_steps, 4); step k covers [t + k dt, t + (k+1) dt).

        Step 0 is the contact-aware state now (EARLY_CONTACT counts as stance, LOST_CONTACT does
        not). Later steps follow the schedule, except that a leg latched in early contact stays
        in stance for the rest of its current swing, as the controller will treat it.
        """
        plan = np.empty((horizon_steps, NUM_LEGS), dtype=bool)
        _plan_contacts(self.time_s + _TIME_EPS_S, float(dt_s), self._offsets_s,
                       self.stance_duration_s, self.swing_duration_s, self._cycle_s,
                       self._early_latched, self.normalized_phase, self.leg_states, plan)
        return plan

    def phase_observation(self) -> np.ndarray:
        """(4,) in [-1, 1): the stance phase, or the swing phase minus 1 (scheduled state)."""
        return np.where(
            self.desired_leg_states == LegState.SWING,
            self.normalized_phase - 1.0,
            self.normalized_phase,
        )


@numba.njit(cache=True, nogil=True)
def _update_legs(t_s: float, offsets_s: np.ndarray, stance_s: float, swing_s: float,
                 cycle_s: float, check_phase: float, contacts: np.ndarray,
                 latched: np.ndarray, desired_out: np.ndarray, states_out: np.ndarray,
                 phases_out: np.ndarray, lifted_out: np.ndarray) -> None:
    """GaitScheduler.update for the four legs (``t_s`` includes the boundary guard); the
    early-contact latch in ``latched`` is read and written, the desired state read as the
    previous one before it is overwritten."""
    for leg in range(NUM_LEGS):
        in_cycle = (t_s + offsets_s[leg]) % cycle_s
        if in_cycle < stance_s:
            phase = min(in_cycle / stance_s, _PHASE_MAX)
            new_swing = False
            latched[leg] = False
            lost = phase >= check_phase and not contacts[leg]
            desired_out[leg] = _STANCE
            states_out[leg] = _LOST if lost else _STANCE
        else:
            phase = min((in_cycle - stance_s) / swing_s, _PHASE_MAX)
            new_swing = desired_out[leg] != _SWING
            if new_swing:
                latched[leg] = False  # a new swing clears the early-contact latch
            if phase >= check_phase and contacts[leg]:
                latched[leg] = True
            desired_out[leg] = _SWING
            states_out[leg] = _EARLY if latched[leg] else _SWING
        phases_out[leg] = phase
        lifted_out[leg] = new_swing


@numba.njit(cache=True, nogil=True)
def _plan_contacts(now_s: float, dt_s: float, offsets_s: np.ndarray, stance_s: float,
                   swing_s: float, cycle_s: float, latched: np.ndarray, phases: np.ndarray,
                   states: np.ndarray, plan: np.ndarray) -> None:
    """GaitScheduler.contact_schedule into ``plan`` (horizon, 4); ``now_s`` includes the
    boundary guard. The float operations of the numpy reference in
    tests/test_kernel_references.py, in its order (``k * dt + (now + offset)``, its mod, the
    remaining swing ``(1 - phase) * swing_s``)."""
    for k in range(plan.shape[0]):
        step_s = float(k) * dt_s
        for leg in range(NUM_LEGS):
            if k == 0:
                state = states[leg]
                plan[0, leg] = state == _STANCE or state == _EARLY
                continue
            stance = (step_s + (now_s + offsets_s[leg])) % cycle_s < stance_s
            if not stance and latched[leg]:
                stance = step_s < (1.0 - phases[leg]) * swing_s - _TIME_EPS_S
            plan[k, leg] = stance
