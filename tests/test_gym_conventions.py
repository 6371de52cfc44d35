"""Gymnasium conventions of the piars environments: clipping, time limits, image axes, render."""

import inspect
import re

import gymnasium as gym
import numpy as np
import pytest

import piars  # noqa: F401  (registers the environments)
from piars import envs
from piars.envs.control.controller import ACTION_NAMES
from piars.envs.flat_ground import make_flat_ground
from piars.envs.locomotion_env import LocomotionEnvConfig
from piars.errors import ConfigError


def test_out_of_bound_actions_are_clipped_and_the_strict_flag_refuses_them():
    clipped = make_flat_ground(time_limit_s=1.0, randomize_dynamics=False)
    bounded = make_flat_ground(time_limit_s=1.0, randomize_dynamics=False)
    action = np.zeros(20)
    action[[0, 16, 19]] = (2.0, -7.5, 1.5)
    try:
        clipped.reset(seed=4)
        bounded.reset(seed=4)
        got = clipped.step(action)
        want = bounded.step(np.clip(action, -1.0, 1.0))
        # the same step as the clipped action, and the observation's previous action is clipped
        np.testing.assert_array_equal(got[0]["proprio"], want[0]["proprio"])
        assert got[1] == want[1]
        np.testing.assert_array_equal(got[0]["proprio"][28:48], np.clip(action, -1, 1))
    finally:
        clipped.close()
        bounded.close()
    strict = gym.make("piars/FlatGround-v0", strict_actions=True, disable_env_checker=True)
    try:
        strict.reset(seed=0)
        name = re.escape(ACTION_NAMES[0])
        with pytest.raises(ValueError, match=rf"^action\[0\] \({name}\) must be .*got 2.0$"):
            strict.step(action)
        with pytest.raises(ValueError, match=r"^action\[2\] .* got nan$"):
            strict.step(np.where(np.arange(20) == 2, np.nan, 0.0))
    finally:
        strict.close()


def test_registered_horizon_is_the_task_time_limit():
    dt_s = LocomotionEnvConfig().policy_dt_s
    assert envs.POLICY_DT_S == dt_s
    for env_id, (entry_point, time_limit_s, kwargs) in envs._ENVIRONMENTS.items():
        module, _, name = entry_point.partition(":")
        factory = getattr(__import__(module, fromlist=[name]), name)
        if "task" in kwargs:  # a height-scan reference: the time limit is its course's
            factory = __import__(module, fromlist=["x"]).task_versions
            assert envs._ENVIRONMENTS[factory(kwargs["task"])[-1]][1] == time_limit_s, env_id
        else:
            default = inspect.signature(factory).parameters["time_limit_s"].default
            assert default == time_limit_s, env_id
        assert envs.default_episode_steps(env_id) == round(time_limit_s / dt_s) > 0, env_id
        env = gym.make(env_id, disable_env_checker=True)
        try:
            assert env.spec.max_episode_steps == envs.default_episode_steps(env_id), env_id
        finally:
            env.close()


def test_the_spec_horizon_follows_a_time_limit_given_to_gym_make():
    """A bare gym.make(id, time_limit_s=T) (no piars config in between): the spec's horizon
    is the episode's, and the episode ends there."""
    env = gym.make("piars/FlatGround-v0", time_limit_s=0.5, randomize_dynamics=False)
    longer = gym.make("piars/FlatGround-v0", time_limit_s=50.0)
    try:
        assert env.spec.max_episode_steps == 10 and longer.spec.max_episode_steps == 1000
        env.reset(seed=0)
        steps, done = 0, False
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(20, np.float32))
            steps, done = steps + 1, terminated or truncated
        assert (steps, truncated, info["termination_reason"]) == (10, True, "time_limit")
    finally:
        env.close()
        longer.close()


def test_time_limit_wrapper_and_the_env_truncate_on_the_same_step():
    env = gym.make("piars/FlatGround-v0", time_limit_s=0.5, max_episode_steps=10,
                   randomize_dynamics=False)
    try:
        assert env.spec.max_episode_steps == 10
        env.reset(seed=0)
        steps = 0
        truncated = terminated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(np.zeros(20, np.float32))
            steps += 1
        assert (steps, truncated, info["termination_reason"]) == (10, True, "time_limit")
    finally:
        env.close()


def test_render_mode_human_says_why_not():
    with pytest.raises(ConfigError, match=r"render_mode='human' .*headless.*rgb_array"):
        gym.make("piars/FlatGround-v0", render_mode="human")
    with pytest.raises(ConfigError, match="render_mode"):
        make_flat_ground(render_mode="ansi")


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
def test_render_mode_human_names_the_engine_in_use(engine):
    with pytest.raises(ConfigError, match=rf"engine='{engine}'") as exc:
        make_flat_ground(render_mode="human", engine=engine)
    assert len(str(exc.value).splitlines()) == 1


def test_render_without_a_render_mode_warns_as_gymnasium_envs_do():
    env = gym.make("piars/FlatGround-v0", disable_env_checker=True)
    try:
        env.reset(seed=0)
        with pytest.warns(UserWarning, match=r"without specifying any render mode.*"
                                             r"piars/FlatGround-v0.*rgb_array"):
            assert env.render() is None
    finally:
        env.close()


def test_info_time_s_is_the_step_count_times_the_step():
    env = make_flat_ground(time_limit_s=3.0, randomize_dynamics=False)
    try:
        _, info = env.reset(seed=0)
        assert info["time_s"] == 0.0
        for k in range(1, 61):
            _, _, terminated, truncated, info = env.step(np.zeros(20))
            # exactly the decimal time (a running sum reads 2.9699999999999807 at 2.97 s)
            assert info["time_s"] == round(k * 0.05, 2), (k, info["time_s"])
            if terminated or truncated:
                break
        assert k == 60 and info["termination_reason"] == "time_limit"
    finally:
        env.close()


def test_pybullet_build_banner_stays_off_stdout():
    import subprocess
    import sys

    code = ("import gymnasium as gym, piars\n"
            "env = gym.make('piars/FlatGround-v0', engine='pybullet')\n"
            "env.reset(seed=0)\nenv.close()\nprint('done')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=True)
    assert proc.stdout == "done\n"
