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
from piars.envs.physics import ENGINES
from piars.envs.scene import FlatScene
from piars.envs.task_interface import ForwardTask
from piars.errors import ConfigError


@pytest.fixture(params=ENGINES)
def engine(request):
    return request.param


def test_registered_and_passes_env_checker(engine):
    env = gymnasium.make("piars/FlatGround-v0", time_limit_s=2.0, engine=engine)
    assert env.action_space.shape == (20,)
    assert env.observation_space["proprio"].shape == (PROPRIO_DIM,)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_reset_is_seeded_and_observation_is_sane(engine):
    env = make_flat_ground(time_limit_s=2.0, engine=engine)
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
    env = make_flat_ground(time_limit_s=1.0, engine="mujoco")
    env.reset(seed=0)
    action = np.zeros(20)
    action[16] = np.nan
    with pytest.raises(ValueError, match="com_height"):
        env.step(action)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    env.close()


def test_unknown_engine_and_closed_env_give_clear_errors():
    with pytest.raises(ConfigError, match=r"^engine: must be one of 'mujoco', 'pybullet', "
                                          r"got 'bullet'$"):
        gymnasium.make("piars/FlatGround-v0", engine="bullet")
    for engine in ENGINES:
        env = make_flat_ground(time_limit_s=1.0, engine=engine)
        env.reset(seed=0)
        env.close()
        with pytest.raises(RuntimeError, match="closed"):
            env.step(np.zeros(20))
        with pytest.raises(RuntimeError, match="closed"):
            env.reset(seed=0)
        env.close()  # closing twice is harmless


def test_time_limit_truncates(engine):
    env = make_flat_ground(time_limit_s=0.5, engine=engine)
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


def test_low_base_terminates_with_fell(engine):
    env = LocomotionEnv(HighGroundScene(), ForwardTask(), config=LocomotionEnvConfig(),
                        engine=engine)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(20))
    assert terminated and not truncated and info["termination_reason"] == "fell"
    env.close()


def test_qp_failure_ends_the_episode_before_the_simulator(engine):
    env = make_flat_ground(time_limit_s=5.0, engine=engine)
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


def test_non_finite_state_ends_the_episode(engine):
    env = make_flat_ground(time_limit_s=5.0, engine=engine)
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


def _walk(seed: int, seconds: float = 20.0, engine: str = "mujoco"):
    env = make_flat_ground(time_limit_s=seconds, randomize_dynamics=True, engine=engine)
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


def _check_walks(seeds, allowed_failures, engine="mujoco"):
    results = [_walk(seed, engine=engine) for seed in seeds]
    failures = [r for r in results if r[0] != "time_limit"]
    assert len(failures) <= allowed_failures, results
    for reason, speed, yaw_drift in results:
        if reason == "time_limit":
            assert 0.15 <= speed <= 0.45, results
            assert yaw_drift < 0.3, results


def test_action_zero_walks_with_dynamics_randomisation(engine):
    """The suite's check of the walk: 3 randomised seeds, none may fall (the slow test below
    asks the same of 20 seeds, allowing one)."""
    _check_walks(range(100, 103), allowed_failures=0, engine=engine)


@pytest.mark.slow  # `make test` leaves it out; `pytest -m slow` runs it
@pytest.mark.timeout(1800)  # 400 simulated seconds: past the suite's 600 s on a busy machine
@pytest.mark.parametrize("engine", ENGINES)
def test_action_zero_walks_twenty_seeds(engine):
    """Action 0 walks 20 s at 0.15-0.45 m/s in at least 19 of 20 seeds, on both engines: the
    controller must walk with either simulator under dynamics randomisation (the MuJoCo run
    costs about a third of the PyBullet one)."""
    _check_walks(range(20), allowed_failures=1, engine=engine)


def test_fast_resets_keep_the_robot_and_still_walk():
    env = make_flat_ground(time_limit_s=1.0, config=LocomotionEnvConfig(full_reset_every=3),
                           engine="pybullet")
    body_ids = []
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        body_ids.append(env.world.body_id)
        assert obs["proprio"][20:24].tolist() == [1.0] * 4
        for _ in range(20):
            _, _, terminated, truncated, info = env.step(np.zeros(20))
        assert truncated and info["termination_reason"] == "time_limit"
        assert info["base_position"][0] > 0.08
    # Resets 2 and 3 reuse the first body; the fourth is a full reset again.
    assert body_ids[0] == body_ids[1] == body_ids[2]
    env.close()
