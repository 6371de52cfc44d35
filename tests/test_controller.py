"""The locomotion controller: every command dimension does what it says, on flat ground.

Rollouts run without dynamics randomisation (the walking test in test_flat_ground.py has it) and
are measured from ground truth: a scene that records the toes every physics step.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from piars.envs.control.controller import (
    ACTION_HIGH,
    ACTION_LOW,
    ACTION_NAMES,
    NOMINAL_FOOTHOLDS_XY,
    ControllerConfig,
    decode_action,
)
from piars.envs.locomotion_env import LocomotionEnv, LocomotionEnvConfig
from piars.envs.physics import ENGINES
from piars.envs.physics.settings import ENGINE_TIME_STEP_S, PhysicsSettings
from piars.envs.randomization import DynamicsRandomization
from piars.envs.robot import kinematics
from piars.envs.robot.laikago import rpy_from_quaternion
from piars.envs.scene import FlatScene
from piars.envs.task_interface import ForwardTask
from piars.errors import ConfigError


class RecordingScene(FlatScene):
    """Flat ground that records base and toes every control update (10 ms) and can push the
    base."""

    def __init__(self, push_force_n=None, push_start_s=0.0, push_duration_s=0.0):
        super().__init__()
        self.env = None
        self.push_force_n = push_force_n
        self.push_start_s = push_start_s
        self.push_duration_s = push_duration_s
        self.samples = []

    def update(self, world, time_s):
        robot = self.env.robot
        if self.push_force_n is not None:
            pushing = self.push_start_s <= time_s < self.push_start_s + self.push_duration_s
            world.set_base_external_force(self.push_force_n if pushing else None)
        pos, quat = np.zeros(3), np.zeros(4)
        world.read_base(pos, quat, np.zeros(3), np.zeros(3))
        contacts = np.zeros(4, dtype=bool)
        world.read_contacts(contacts, np.zeros(4))
        self.samples.append((time_s, pos, quat, world.toe_positions_world(), contacts))
        del robot


@functools.cache
def rollout(engine: str, action_items: tuple, seconds: float = 5.0, push=None):
    action = np.zeros(20)
    for index, value in action_items:
        action[index] = value
    scene = RecordingScene(*(push or ()))
    env = LocomotionEnv(scene, ForwardTask(), config=LocomotionEnvConfig(
        time_limit_s=seconds, randomization=DynamicsRandomization.off()), engine=engine)
    scene.env = env
    env.reset(seed=0)
    states = []
    while True:
        _, _, terminated, truncated, info = env.step(action)
        states.append(env.robot_state())
        if terminated or truncated:
            break
    env.close()
    return info, states, scene.samples


@pytest.fixture(params=ENGINES)
def engine(request):
    return request.param


def _late(states, fraction=0.4):
    return states[int(len(states) * fraction):]


def test_action_decoding_ranges_and_errors():
    np.testing.assert_allclose(decode_action(-np.ones(20)), ACTION_LOW)
    np.testing.assert_allclose(decode_action(np.ones(20)), ACTION_HIGH)
    mid = decode_action(np.zeros(20))
    assert mid[16] == pytest.approx(0.445) and mid[19] == 0.0
    assert ACTION_NAMES[16] == "com_height" and ACTION_NAMES[12] == "swing_height_FR"
    bad = np.zeros(20)
    bad[19] = np.nan
    with pytest.raises(ConfigError, match=r"action\[19\] \(twist\)"):
        decode_action(bad)
    bad[19] = 1.5
    with pytest.raises(ValueError, match="twist"):
        decode_action(bad)
    with pytest.raises(ConfigError, match="shape"):
        decode_action(np.zeros(19))


@pytest.mark.parametrize("time_step_s, control_steps, mpc_steps", [(0.001, 10, 20),
                                                                   (0.002, 5, 10)])
def test_controller_periods_are_in_seconds_at_any_physics_step(time_step_s, control_steps,
                                                                mpc_steps):
    config = LocomotionEnvConfig(physics=PhysicsSettings(time_step_s=time_step_s),
                                 randomization=DynamicsRandomization.off())
    env = LocomotionEnv(FlatScene(), ForwardTask(), config=config, engine="mujoco")
    try:
        env.reset(seed=0)
        controller = env.controller
        assert (controller.control_period_steps, controller.mpc_period_steps) == (control_steps,
                                                                                   mpc_steps)
        assert controller.control_dt_s == pytest.approx(0.01)
        assert env.config.physics_steps_per_policy_step == round(0.05 / time_step_s)
        env.step(np.zeros(20))
        assert controller.time_s == pytest.approx(0.05)
    finally:
        env.close()


def test_controller_periods_must_fit_the_physics_step():
    with pytest.raises(ConfigError, match="mpc_period_s must be a positive multiple of "
                                          "control_period_s"):
        ControllerConfig(control_period_s=0.01, mpc_period_s=0.015)
    with pytest.raises(ConfigError, match="control_period_s must be in"):
        ControllerConfig(control_period_s=0.0)
    config = LocomotionEnvConfig(physics=PhysicsSettings(time_step_s=0.002),
                                 controller=ControllerConfig(control_period_s=0.005,
                                                             mpc_period_s=0.01),
                                 policy_dt_s=0.05)
    env = LocomotionEnv(FlatScene(), ForwardTask(), config=config, engine="mujoco")
    try:
        with pytest.raises(ConfigError, match=r"controller.control_period_s must be a positive "
                                              r"multiple of the physics time step 0.002"):
            env.reset(seed=0)
    finally:
        env.close()
    with pytest.raises(ConfigError, match="policy_dt_s must be a positive multiple of the "
                                          "physics time step 0.002"):
        LocomotionEnvConfig(physics=PhysicsSettings(time_step_s=0.002), policy_dt_s=0.051)
    assert PhysicsSettings().for_engine("pybullet").time_step_s == ENGINE_TIME_STEP_S["pybullet"]
    with pytest.raises(ConfigError, match="engine must be one of"):
        PhysicsSettings().for_engine("bullet")


def test_com_height_command(engine):
    low = np.mean([s.base_position_world[2] for s in _late(rollout(engine, ((16, -1.0),))[1])])
    high = np.mean([s.base_position_world[2] for s in _late(rollout(engine, ((16, 1.0),))[1])])
    assert high - low >= 0.035
    assert abs(low - 0.42) < 0.015 and abs(high - 0.47) < 0.015


def test_twist_command(engine):
    info, states, _ = rollout(engine, ((19, 1.0),), seconds=6.0)
    assert info["termination_reason"] == "time_limit"
    late = _late(states, 0.3)
    t = np.array([s.time_s for s in late])
    yaw = np.unwrap([s.yaw_rad for s in late])
    rate = np.polyfit(t, yaw, 1)[0]
    assert abs(rate - 0.2) <= 0.05


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pitch_command(engine, sign):
    info, states, _ = rollout(engine, ((18, sign),))
    assert info["termination_reason"] == "time_limit"
    pitch = np.mean([s.rpy_rad[1] for s in _late(states)])
    assert abs(pitch - 0.2 * sign) <= 0.05


def _touchdowns_yaw(samples, t_min=1.5, min_flight_s=0.08):
    """Ground-truth toe positions at each touchdown (after a real swing), per leg, in the
    yaw-aligned frame at the base (the frame the footholds are commanded in)."""
    found = {leg: [] for leg in range(4)}
    last_contact_s = np.zeros(4)
    for (_, _, _, _, c0), (t, pos, quat, toes, c1) in zip(samples, samples[1:], strict=False):
        yaw = rpy_from_quaternion(quat)[2]
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        for leg in np.flatnonzero(c1 & ~c0):
            # A stance foot that flickers out of contact for a moment is not a new foothold.
            if t >= t_min and t - last_contact_s[leg] >= min_flight_s:
                found[leg].append(rot.T @ (toes[leg] - pos))
        last_contact_s[c1] = t
    return {leg: np.array(v) for leg, v in found.items()}


def _mean_touchdown_xy(engine, action_items):
    info, _, samples = rollout(engine, action_items)
    assert info["termination_reason"] == "time_limit"
    touchdowns = _touchdowns_yaw(samples)
    assert all(len(v) >= 4 for v in touchdowns.values())
    return np.array([touchdowns[leg][:, :2].mean(axis=0) for leg in range(4)])


def test_foothold_offsets_move_footholds(engine):
    nominal = _mean_touchdown_xy(engine, ())
    # At action 0 the feet aim 2.5 cm ahead of nominal.
    np.testing.assert_allclose(nominal - NOMINAL_FOOTHOLDS_XY, [[0.025, 0.0]] * 4, atol=0.02)
    forward = _mean_touchdown_xy(engine, tuple((3 * leg, 1.0) for leg in range(4)))
    np.testing.assert_allclose(forward[:, 0] - nominal[:, 0], 0.075, atol=0.02)
    backward = _mean_touchdown_xy(engine, tuple((3 * leg, -1.0) for leg in range(4)))
    np.testing.assert_allclose(backward[:, 0] - nominal[:, 0], -0.075, atol=0.02)
    left = _mean_touchdown_xy(engine, tuple((3 * leg + 1, 1.0) for leg in range(4)))
    np.testing.assert_allclose(left[:, 1] - nominal[:, 1], 0.05, atol=0.02)


def _mean_apex_above_liftoff(samples, t_min=1.5):
    """Mean over swings of the toe's highest point above its lift-off height (world z)."""
    apexes = []
    for leg in range(4):
        z = np.array([s[3][leg, 2] for s in samples if s[0] >= t_min])
        contact = np.array([s[4][leg] for s in samples if s[0] >= t_min])
        start = None
        for i in range(1, len(z)):
            if contact[i - 1] and not contact[i]:
                start = i
            elif start is not None and contact[i] and not contact[i - 1]:
                apexes.append(z[start:i].max() - z[start - 1])
                start = None
    return float(np.mean(apexes))


def test_swing_height_command_changes_apex(engine):
    low = _mean_apex_above_liftoff(
        rollout(engine, tuple((12 + leg, -1.0) for leg in range(4)))[2])
    high = _mean_apex_above_liftoff(
        rollout(engine, tuple((12 + leg, 1.0) for leg in range(4)))[2])
    assert high - low > 0.03  # commanded 0.05 m apart
    assert 0.03 < low < 0.08 and 0.07 < high < 0.13


def test_lateral_push_is_recovered(engine):
    # 150 N sideways on the base for 0.1 s (15 N s: +0.6 m/s for the 25.6 kg robot) at t = 2 s.
    push = ((0.0, 150.0, 0.0), 2.0, 0.1)
    info, states, _ = rollout(engine, (), seconds=6.0, push=push)
    assert info["termination_reason"] == "time_limit"
    during = [s for s in states if 2.0 <= s.time_s <= 2.4]
    assert max(s.base_velocity_world[1] for s in during) > 0.3  # the push did push
    after = [s for s in states if s.time_s >= 4.5]
    assert max(abs(s.base_velocity_yaw[1]) for s in after) < 0.2
    assert np.mean([s.base_velocity_world[0] for s in after]) > 0.15  # walking on
    assert max(abs(s.rpy_rad[0]) for s in after) < 0.1


def test_nominal_swing_foot_lands_level(engine):
    _, states, _ = rollout(engine, ())
    feet = np.array([s.foot_positions_base for s in _late(states)])
    # Stance feet stay under the hips: the nominal footholds' lateral positions.
    np.testing.assert_allclose(np.median(feet[:, :, 1], axis=0), NOMINAL_FOOTHOLDS_XY[:, 1],
                               atol=0.03)
    assert kinematics.NUM_LEGS == 4
