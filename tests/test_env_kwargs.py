"""env.kwargs is checked against the environment's constructor when a config loads."""

from __future__ import annotations

import pytest

from piars.cli import main
from piars.config import load_config
from piars.env_kwargs import check_env_kwargs, episode_steps
from piars.errors import ConfigError
from piars.runtime.rollout import make_env

STONES = "piars/UnevenSteppingStones-v0"


def test_a_misspelt_key_is_named_with_the_closest_one(capsys):
    with pytest.raises(ConfigError, match=r"env\.kwargs\.time_limt_s .*did you mean "
                                          r"time_limit_s\?"):
        load_config("piars_quick", overrides=["env.kwargs.time_limt_s=3"])
    # --print-config accepts no typo either: one line, exit code 2
    assert main(["train", "--preset", "piars_quick", "env.kwargs.time_limt_s=3",
                 "--print-config"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "time_limit_s" in err


def test_a_value_of_the_wrong_type_is_named_with_the_type_allowed():
    with pytest.raises(ConfigError, match=r"env\.kwargs\.time_limit_s='abc' .*a number"):
        load_config("piars_quick", overrides=["env.kwargs.time_limit_s=abc"])
    with pytest.raises(ConfigError, match=r"env\.kwargs\.cameras=3 .*true or false"):
        check_env_kwargs(STONES, {"cameras": 3})
    with pytest.raises(ConfigError, match=r"env\.kwargs\.engine='bullet' .*mujoco, pybullet"):
        check_env_kwargs(STONES, {"engine": "bullet"})
    with pytest.raises(ConfigError, match=r"env\.kwargs\.time_limit_s=-1 .*positive"):
        check_env_kwargs(STONES, {"time_limit_s": -1})
    with pytest.raises(ConfigError, match=r"env\.max_episode_steps"):
        check_env_kwargs(STONES, {"max_episode_steps": 5})


def test_good_kwargs_pass_including_those_a_gymnasium_env_hands_to_its_base_class():
    check_env_kwargs(STONES, {"time_limit_s": 5, "engine": "pybullet", "cameras": False,
                              "randomize_dynamics": False})
    # HalfCheetahEnv takes **kwargs and passes them to MujocoEnv, which takes `width`
    check_env_kwargs("HalfCheetah-v5", {"reset_noise_scale": 0.2, "width": 64})
    with pytest.raises(ConfigError, match=r"did you mean reset_noise_scale"):
        check_env_kwargs("HalfCheetah-v5", {"reset_nois_scale": 0.2})
    with pytest.raises(ConfigError, match=r"env\.kwargs\.gg is not a keyword of Pendulum-v1"):
        check_env_kwargs("Pendulum-v1", {"gg": 9.8})


def test_the_spec_horizon_follows_a_shorter_time_limit():
    assert episode_steps(STONES, {"time_limit_s": 5}, 800) == 100
    assert episode_steps(STONES, {"time_limit_s": 5.01}, 800) == 101  # the env's own last step
    assert episode_steps(STONES, {"time_limit_s": 60}, 800) == 800
    assert episode_steps("Pendulum-v1", {"time_limit_s": 5}, 200) == 200
    assert episode_steps(STONES, {"time_limit_s": 5}, None) == 100  # None: the registry's 800
    env = make_env(STONES, {"time_limit_s": 5, "cameras": False}, 800)
    try:
        assert env.spec.max_episode_steps == 100
    finally:
        env.close()
