"""One episode of a policy on an environment: the loop every evaluation and reference shares.

`run_episode(env, act, seed)` resets the environment with the seed, steps it with
``act(observation)`` until it terminates or truncates, and returns the return, the length and
the last ``info``, from which `Episode` reads what piars tasks report (success, distance,
termination reason). A policy that reads the environment itself, such as the scripted oracle,
ignores the observation: ``run_episode(env, lambda obs: oracle.act(env), seed)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np


def episode_outcome(info: Mapping[str, Any]) -> tuple[bool | None, float | None]:
    """(success, distance travelled in m) from an episode's last ``info``; None where the env
    reports it not."""
    success, distance = info.get("success"), info.get("distance_travelled_m")
    return (None if success is None else bool(success),
            None if distance is None else float(distance))


@dataclass(frozen=True)
class Episode:
    seed: int
    episode_return: float  # the sum of the rewards, each as a Python float, in step order
    steps: int
    terminated: bool
    truncated: bool
    info: Mapping[str, Any]  # the last step's info

    @property
    def success(self) -> bool | None:
        """info["success"] at the end; None where the env reports no success signal."""
        return episode_outcome(self.info)[0]

    @property
    def distance_m(self) -> float | None:
        """info["distance_travelled_m"] at the end; None where the env reports none."""
        return episode_outcome(self.info)[1]

    @property
    def termination_reason(self) -> str:
        """The piars reason (info["termination_reason"]); for other envs, "max_episode_steps"
        on truncation (the TimeLimit wrapper's horizon) and "terminated" otherwise."""
        reason = self.info.get("termination_reason")
        if reason:
            return str(reason)
        return "max_episode_steps" if self.truncated else "terminated"


def run_episode(env: gym.Env, act: Callable[[Any], np.ndarray], seed: int) -> Episode:
    """Reset with `seed`, then ``env.step(act(observation))`` until the episode ends."""
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            return Episode(seed, total, steps, bool(terminated), bool(truncated), info)
