"""ARS as an algorithm object: on MuJoCo's linear policies, and end-to-end on the paper's network.

One iteration: the N directions and 2N rollouts of `ParameterSearch.training_specs` (each pair
on one environment seed), then `ParameterSearch.step` (`ars_update` on theta, the merge of the
observation statistics for V2 variants). ``ars_e2e`` is the same search over every parameter
of the paper's network (phi and head, about 611k), the baseline PI-ARS is compared with.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from torch import nn

from piars.algos.interface import ARS_CURVE_LABELS, Counters, EvalEpisode, IterationResult
from piars.algos.search import ParameterSearch
from piars.config import Config
from piars.nets.policy import VisualPolicyConfig, make_visual_policy, visual_policy_config
from piars.runtime.backends import Backend
from piars.runtime.noise import STREAM_INIT, torch_generator
from piars.runtime.policies import make_policy
from piars.runtime.rollout import RolloutResult, make_env


class ARS:
    """ARS (V1, V1-t, V2, V2-t) over the parameters `search` perturbs."""

    curve_labels = ARS_CURVE_LABELS

    def __init__(self, name: str, label: str, search: ParameterSearch) -> None:
        self.name = name
        self.label = label
        self.search = search

    @property
    def theta(self) -> np.ndarray:
        return self.search.theta

    @property
    def policy(self) -> nn.Module:
        return self.search.policy

    def episodes_per_iteration(self) -> int:
        return 2 * self.search.config.ars.num_directions

    def collect(self, counters: Counters) -> tuple[np.ndarray, list[RolloutResult]]:
        """The N directions of the iteration and their 2N rollouts (+ then - per pair)."""
        offsets, specs = self.search.training_specs(counters.iteration)
        return offsets, self.search.run(specs)

    def update(self, counters: Counters,
               collected: tuple[np.ndarray, list[RolloutResult]]) -> IterationResult:
        offsets, results = collected
        metrics = self.search.step(offsets, results)
        return IterationResult(len(results), sum(r.steps for r in results), metrics)

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        return self.search.evaluate(env_seeds)

    def state_dict(self) -> dict[str, Any]:
        return self.search.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.search.load_state_dict(state)

    def start_from(self, network: dict[str, Any]) -> None:
        self.search.start_from(network)

    def close(self) -> None:
        self.search.close()


def env_spaces(config: Config) -> tuple[Any, Any]:
    """(observation space, action space) of the configured task."""
    probe = make_env(config.env.id, config.env.kwargs, config.env.max_episode_steps)
    try:
        return probe.observation_space, probe.action_space
    finally:
        probe.close()


def search_network_config(config: Config) -> VisualPolicyConfig:
    """The paper's network for ARS-searched policies: the engine normalises observations (V2
    variants), so the network is built without its internal normaliser."""
    return visual_policy_config(config.policy.name, config.policy.kwargs, config.algo,
                                normalize_observations=False)


def make_ars(config: Config, backend: Backend | None = None) -> ARS:
    """``algo=ars``: ARS over ``policy.name`` (MuJoCo: a linear policy), ``policy.searched``."""
    observation_space, action_space = env_spaces(config)
    p = config.policy
    policy = make_policy(p.name, p.kwargs, observation_space, action_space,
                         torch_generator(config.seed, STREAM_INIT))
    search = ParameterSearch(config, policy, p.searched, (p.name, dict(p.kwargs)), backend)
    return ARS("ars", f"ars {config.ars.variant}", search)


def make_end_to_end_ars(config: Config, backend: Backend | None = None) -> ARS:
    """``algo=ars_e2e``: ARS over every parameter of the paper's network, no PI."""
    network = search_network_config(config)
    observation_space, action_space = env_spaces(config)
    policy = make_visual_policy(observation_space, action_space,
                                torch_generator(config.seed, STREAM_INIT), config=network)
    search = ParameterSearch(config, policy, None, ("visual", {"config": network}), backend)
    return ARS("ars_e2e", "ars_e2e", search)
