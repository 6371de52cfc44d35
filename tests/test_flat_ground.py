"""piars/FlatGround-v0: Gymnasium API, observation, termination reasons, and the walk."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import piars  # noqa: F401  (registers the environments)
from piars.envs.control.mpc import MPCSolution
from piars.envs.flat_ground import make_flat_ground
from piars.envs.locomotion_env import (
    PROPRIO_DIM,
    TERMINATION_REASONS,
    LocomotionEnv,
    LocomotionEnvConfig,
)
from piars.envs.scene import FlatScene
from piars.envs.task import ForwardTask


def test_registered_and_passes_env_checker():
    env = gymnasium.make("piars/FlatGround-v0", time_limit_s=2.0)
    assert env.action_space.shape == (20,)
    assert env.observation_space["proprio"].shape == (PROPRIO_DIM,)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_reset_is_seeded_and_observation_is_sane():
    env = make_flat_ground(time_limit_s=2.0)
    obs_a, info = env.reset(seed=7)
    obs_b, _ = env.reset(seed=7)
    np.testing.assert_array_equal(obs_a["proprio"], obs_b["proprio"])
    obs_c, _ = env.reset(seed=8)
    assert not np.array_equal(obs_a["proprio"], obs_c["proprio"])
    p = obs_a["proprio"]
    assert p.dtype == np.float32 and np.isfinite(p).all()
    assert 0.4 < p[0] < 0.5  # CoM height estimate
    assert abs(p[1]) < 0.05 and abs(p[2]) < 0.05
    np.testing.assert_allclose(p[8:20].reshape(4, 3)[:, 2], -0.45, atol=0.03)
    assert p[20:24].tolist() == [1.0] * 4  # all feet down after settling
    np.testing.assert_array_equal(p[28:48], 0.0)
    assert set(info) >= {"base_position", "distance_travelled_m", "success"}
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.full(20, 0.5, np.float32))
    np.testing.assert_allclose(obs["proprio"][28:48], 0.5)
    assert 0.1 < obs["proprio"][3] < 0.6  # estimated forward speed
    assert info["base_position"][0] > 0.02 and reward > 0
    env.close()


def test_bad_action_raises_a_clear_error():
    env = make_flat_ground(time_limit_s=1.0)
    env.reset(seed=0)
    action = np.zeros(20)
    action[16] = np.nan
    with pytest.raises(ValueError, match="com_height"):
        env.step(action)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    env.close()


def test_time_limit_truncates():
    env = make_flat_ground(time_limit_s=0.5)
    env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (truncated or terminated):
        _, _, terminated, truncated, info = env.step(np.zeros(20))
        steps += 1
    assert steps == 10 and truncated and not terminated
    assert info["termination_reason"] == "time_limit"
    assert info["termination_reason"] in TERMINATION_REASONS
    env.close()


class HighGroundScene(FlatScene):
    """Reports the ground 0.4 m higher than it is: the base looks 4 cm above it."""

    def ground_height_m(self, x_world, y_world):
        return 0.4


def test_low_base_terminates_with_fell():
    env = LocomotionEnv(HighGroundScene(), ForwardTask(), config=LocomotionEnvConfig())
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(20))
    assert terminated and not truncated and info["termination_reason"] == "fell"
    env.close()


def test_qp_failure_ends_the_episode_before_the_simulator():
    env = make_flat_ground(time_limit_s=5.0)
    env.reset(seed=0)
    env.step(np.zeros(20))
    before = env.robot.base_position_world.copy()
    sent = env.robot.applied_torques.copy()

    def failing_solve(*args, **kwargs):
        return MPCSolution(np.full((4, 3), np.nan), False, "test failure", 0.0, 0.0)

    env.controller.mpc.solve = failing_solve
    obs, reward, terminated, truncated, info = env.step(np.zeros(20))
    assert terminated and info["termination_reason"] == "qp_failure"
    assert "test failure" in info["qp_status"]
    assert np.isfinite(obs["proprio"]).all() and np.isfinite(env.robot.applied_torques).all()
    # The failing step stopped within one MPC period: the robot barely moved.
    assert np.linalg.norm(env.robot.base_position_world - before) < 0.02
    assert np.isfinite(sent).all()
    env.close()


def test_non_finite_state_ends_the_episode():
    env = make_flat_ground(time_limit_s=5.0)
    env.reset(seed=0)
    robot = env.robot
    original = robot.read_state

    def broken_read_state():
        original()
        robot.base_velocity_world[0] = np.nan

    robot.read_state = broken_read_state
    obs, reward, terminated, truncated, info = env.step(np.zeros(20))
    assert terminated and info["termination_reason"] == "non_finite_state"
    assert reward == 0.0 and np.isfinite(obs["proprio"]).all()
    env.close()


def _walk(seed: int, seconds: float = 20.0):
    env = make_flat_ground(time_limit_s=seconds, randomize_dynamics=True)
    env.reset(seed=seed)
    start = env.robot_state()
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(20))
        if terminated or truncated:
            break
    end = env.robot_state()
    env.close()
    speed = (end.base_position_world[0] - start.base_position_world[0]) / end.time_s
    yaw_drift = abs((end.yaw_rad - start.yaw_rad + np.pi) % (2 * np.pi) - np.pi)
    return info["termination_reason"], speed, yaw_drift


def _check_walks(seeds, allowed_failures):
    results = [_walk(seed) for seed in seeds]
    failures = [r for r in results if r[0] != "time_limit"]
    assert len(failures) <= allowed_failures, results
    for reason, speed, yaw_drift in results:
        if reason == "time_limit":
            assert 0.15 <= speed <= 0.45, results
            assert yaw_drift < 0.3, results


def test_action_zero_walks_with_dynamics_randomisation():
    _check_walks(range(100, 103), allowed_failures=0)


@pytest.mark.slow
def test_action_zero_walks_twenty_seeds():
    _check_walks(range(20), allowed_failures=1)


def test_fast_resets_keep_the_robot_and_still_walk():
    env = make_flat_ground(time_limit_s=1.0,
                           config=LocomotionEnvConfig(full_reset_every=3))
    body_ids = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        body_ids.append(env.robot.body_id)
        assert obs["proprio"][20:24].tolist() == [1.0] * 4
        for _ in range(20):
            _, _, terminated, truncated, info = env.step(np.zeros(20))
        assert truncated and info["termination_reason"] == "time_limit"
        assert info["base_position"][0] > 0.08
    # Resets 2 and 3 reuse the first body; the fourth is a full reset again.
    assert body_ids[0] == body_ids[1] == body_ids[2]
    env.close()
