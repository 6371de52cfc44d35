"""Gait scheduler: trot timing, phases, contact-aware states and the horizon contact schedule."""

import numpy as np
import pytest

from piars.envs.control.gait import TROT, WALK, GaitParams, GaitScheduler, LegState
from piars.errors import ConfigError

FR, FL, RR, RL = 0, 1, 2, 3


def run_schedule(sched: GaitScheduler, t_end_s: float, dt_s: float = 0.001) -> list:
    """Step with contacts equal to the schedule; return (time, desired states, lifted) per step."""
    out = []
    for k in range(1, int(round(t_end_s / dt_s)) + 1):
        t = k * dt_s
        sched.update(t, sched.desired_leg_states == LegState.STANCE)
        out.append((t, sched.desired_leg_states.copy(), sched.lifted_off.copy()))
    return out


def test_trot_durations() -> None:
    sched = GaitScheduler(TROT)
    assert sched.stance_duration_s == pytest.approx(0.3)
    assert sched.swing_duration_s == pytest.approx(0.2)


def test_trot_lift_off_times() -> None:
    # Cycle 0.5 s; FL and RR start at phase 0.5 of 0.6 stance -> lift off at 0.05 s, FR and RL
    # start at 0 -> lift off at 0.3 s; then every 0.5 s.
    sched = GaitScheduler(TROT)
    lifts = {leg: [] for leg in range(4)}
    for t, _, lifted in run_schedule(sched, 1.2):
        for leg in np.flatnonzero(lifted):
            lifts[int(leg)].append(round(t, 3))
    assert lifts[FL] == [0.05, 0.55, 1.05]
    assert lifts[RR] == [0.05, 0.55, 1.05]
    assert lifts[FR] == [0.3, 0.8]
    assert lifts[RL] == [0.3, 0.8]


def test_trot_states_and_phase() -> None:
    sched = GaitScheduler(TROT)
    sched.update(0.10, np.ones(4, dtype=bool))
    # FL/RR swinging for 0.05 of 0.2 s; FR/RL in stance for 0.1 of 0.3 s.
    np.testing.assert_array_equal(
        sched.desired_leg_states, [LegState.STANCE, LegState.SWING, LegState.SWING, LegState.STANCE]
    )
    np.testing.assert_allclose(sched.normalized_phase, [1 / 3, 0.25, 0.25, 1 / 3], atol=1e-6)
    np.testing.assert_allclose(sched.phase_observation(), [1 / 3, -0.75, -0.75, 1 / 3], atol=1e-6)
    # Swing ends at 0.25 s: all four in stance.
    sched.update(0.27, np.ones(4, dtype=bool))
    assert np.all(sched.desired_leg_states == LegState.STANCE)


def test_reset_all_stance() -> None:
    sched = GaitScheduler(TROT)
    sched.update(0.1, np.ones(4, dtype=bool))
    sched.reset()
    assert np.all(sched.leg_states == LegState.STANCE)
    assert np.all(sched.desired_leg_states == LegState.STANCE)
    assert not sched.lifted_off.any()


def test_walk_one_leg_at_a_time() -> None:
    sched = GaitScheduler(WALK)
    max_swinging = 0
    for _, states, _ in run_schedule(sched, 2.0, 0.002):
        max_swinging = max(max_swinging, int(np.sum(states == LegState.SWING)))
    assert max_swinging == 1


def test_early_contact_only_from_check_phase() -> None:
    sched = GaitScheduler(TROT, contact_check_phase=0.4)
    contacts = np.ones(4, dtype=bool)  # every foot reports contact, also the swinging ones
    # FL swing runs 0.05..0.25 s; phase 0.4 at 0.13 s.
    sched.update(0.10, contacts)
    assert sched.leg_states[FL] == LegState.SWING
    sched.update(0.14, contacts)
    assert sched.leg_states[FL] == LegState.EARLY_CONTACT
    assert sched.desired_leg_states[FL] == LegState.SWING
    # Latched for the rest of this swing even if the foot bounces off.
    bounce = contacts.copy()
    bounce[FL] = False
    sched.update(0.16, bounce)
    assert sched.leg_states[FL] == LegState.EARLY_CONTACT
    # Next stance, then the next swing starts unlatched.
    sched.update(0.30, contacts)
    assert sched.leg_states[FL] == LegState.STANCE
    no_contact = np.zeros(4, dtype=bool)
    sched.update(0.56, no_contact)
    assert sched.leg_states[FL] == LegState.SWING


def test_lost_contact_only_from_check_phase() -> None:
    sched = GaitScheduler(TROT)
    contacts = np.ones(4, dtype=bool)
    contacts[FR] = False
    # FR stance 0..0.3 s; phase 0.4 at 0.12 s.
    sched.update(0.05, contacts)
    assert sched.leg_states[FR] == LegState.STANCE
    sched.update(0.13, contacts)
    assert sched.leg_states[FR] == LegState.LOST_CONTACT
    # Contact back: stance again (not latched).
    sched.update(0.14, np.ones(4, dtype=bool))
    assert sched.leg_states[FR] == LegState.STANCE


def test_contact_schedule_previews_the_gait() -> None:
    sched = GaitScheduler(TROT)
    sched.update(0.01, np.ones(4, dtype=bool))
    plan = sched.contact_schedule(10, 0.025)
    assert plan.shape == (10, 4) and plan.dtype == bool
    # FL and RR lift off at 0.05 s: steps at 0.01, 0.035 stance; 0.06 .. 0.235 swing; 0.26 stance.
    np.testing.assert_array_equal(plan[:, FL], [1, 1, 0, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(plan[:, RR], plan[:, FL])
    assert plan[:, FR].all() and plan[:, RL].all()


def test_contact_schedule_uses_contact_aware_state_now() -> None:
    sched = GaitScheduler(TROT)
    contacts = np.ones(4, dtype=bool)
    contacts[FR] = False
    sched.update(0.14, contacts)  # FL/RR early contact, FR lost contact
    plan = sched.contact_schedule(10, 0.025)
    assert not plan[0, FR]
    # Later steps follow the schedule: stance until 0.3 s, then swing.
    assert plan[1:7, FR].all() and not plan[7:, FR].any()
    # FL touched down early at phase 0.45: stance through the rest of its swing and after.
    assert plan[:, FL].all()


def test_bad_params() -> None:
    with pytest.raises(ConfigError):
        GaitParams(0.3, 1.0, (0.0, 0.5, 0.5, 0.0))
    with pytest.raises(ConfigError):
        GaitParams(-0.3, 0.6, (0.0, 0.5, 0.5, 0.0))
    with pytest.raises(ConfigError):
        GaitParams(0.3, 0.6, (0.0, 0.5, 1.5, 0.0))
    with pytest.raises(ConfigError):
        GaitScheduler(TROT, contact_check_phase=1.5)


def test_custom_gait_starting_in_swing_lifts_off_at_first_update() -> None:
    sched = GaitScheduler(GaitParams(0.3, 0.6, (0.7, 0.0, 0.0, 0.7)))
    assert np.all(sched.leg_states == LegState.STANCE)
    assert sched.normalized_phase[FR] == 0.0
    sched.update(0.001, np.ones(4, dtype=bool))
    np.testing.assert_array_equal(sched.lifted_off, [True, False, False, True])
