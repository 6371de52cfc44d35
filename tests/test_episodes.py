"""run_episode: the one episode loop of evaluations, references and benchmarks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from piars.runtime.episodes import Episode, run_episode


class Countdown(gym.Env):
    """Observation: the steps left; reward: the action; ends after `seed % 5 + 2` steps,
    truncated on odd seeds, with piars' info keys when `piars_info`."""

    observation_space = gym.spaces.Box(0.0, 10.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, piars_info: bool) -> None:
        self.piars_info = piars_info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seed_used, self.left = seed, seed % 5 + 2
        return np.array([self.left], np.float32), {}

    def step(self, action):
        self.left -= 1
        done = self.left == 0
        odd = self.seed_used % 2 == 1
        info = {}
        if self.piars_info:
            info = {"success": not odd, "distance_travelled_m": 0.5 * self.seed_used,
                    "termination_reason": "time_limit" if done and odd else "running"}
        obs = np.array([self.left], np.float32)
        return obs, float(action[0]), done and not odd, done and odd, info


def test_run_episode_steps_with_the_policy_until_the_end_and_sums_the_rewards():
    seen = []

    def act(obs):
        seen.append(float(obs[0]))
        return np.array([0.25 * obs[0]], np.float32)

    episode = run_episode(Countdown(piars_info=True), act, seed=3)
    assert isinstance(episode, Episode)
    assert seen == [5.0, 4.0, 3.0, 2.0, 1.0]  # the reset observation first, then each step's
    assert (episode.seed, episode.steps) == (3, 5)
    assert episode.episode_return == pytest.approx(0.25 * (5 + 4 + 3 + 2 + 1))
    assert episode.truncated and not episode.terminated
    assert episode.success is False and episode.distance_m == 1.5
    assert episode.termination_reason == "time_limit"


def test_an_env_without_piars_info_reports_no_outcome_and_a_generic_reason():
    env = Countdown(piars_info=False)
    ended = run_episode(env, lambda obs: np.zeros(1, np.float32), seed=4)
    assert (ended.steps, ended.terminated, ended.truncated) == (6, True, False)
    assert ended.success is None and ended.distance_m is None
    assert ended.termination_reason == "terminated"
    cut = run_episode(env, lambda obs: np.zeros(1, np.float32), seed=1)
    assert cut.termination_reason == "max_episode_steps"
