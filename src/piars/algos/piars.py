"""PI-ARS (paper Algorithm 1): ARS on the policy head, predictive information on the encoder.

The network is the paper's (`piars.nets.policy.VisualPolicy`: encoder phi + head theta). One
iteration, top to bottom:
1. `PIARS.collect`: 2N rollouts of the head's N antithetic directions, with the phi current at
   the start of the iteration (the workers receive the whole network each iteration);
2. `PIARS.update`: the ARS step on the head theta only (`ParameterSearch.step`);
3. in the same step, the merge of the observation statistics the rollouts collected (ARS V2),
   in rollout order;
4. the recorded trajectories (``ars.record_fraction`` of the rollouts; 1 in the paper) into
   the replay buffer;
5. ``pi.steps_per_iteration`` (2) PI gradient steps on phi and the auxiliary networks, on
   batches normalised with the statistics the next rollouts will use.

Observation normalisation is the engine's (V2 variants normalise in the workers), so the
network is built without its internal normaliser. Every random draw comes from a stream derived
from the run seed: PI batches of iteration i from (seed, STREAM_PI_SAMPLE, i), the auxiliary
networks from (seed, STREAM_PI_INIT); a resumed run repeats exactly what an uninterrupted one
does.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from piars.algos.ars_algorithm import env_spaces, search_network_config
from piars.algos.interface import ARS_CURVE_LABELS, Counters, EvalEpisode, IterationResult
from piars.algos.pi import PIConfig, PITrainer
from piars.algos.search import ParameterSearch
from piars.config import Config
from piars.errors import ConfigError
from piars.nets.encoder import PROPRIO_KEY, as_observation_dict
from piars.nets.policy import VisualPolicy, make_visual_policy
from piars.runtime.backends import Backend
from piars.runtime.noise import STREAM_INIT, stream_rng, torch_generator
from piars.runtime.replay import ReplayBuffer, ReplayConfig
from piars.runtime.rollout import RolloutResult

# Seed streams of this module; far from the engine's small numbers so they never collide.
STREAM_PI_INIT = 101
STREAM_PI_SAMPLE = 102


class PIARS:
    """ARS on the head, PI on the encoder, alternating (1 ARS step, then 2 PI steps)."""

    name = "piars"
    label = "piars"
    curve_labels = ARS_CURVE_LABELS

    def __init__(self, config: Config, backend: Backend | None = None) -> None:
        self.pi_config: PIConfig = config.pi
        self.replay_config: ReplayConfig = config.replay
        if not config.ars.record_fraction > 0:
            raise ConfigError(f"ars.record_fraction={config.ars.record_fraction}: algo=piars "
                              "trains phi on recorded rollouts, so it must be in (0, 1] "
                              "(the paper records all: 1)")
        self.config = config
        network = search_network_config(config)
        observation_space, action_space = env_spaces(config)
        self.policy: VisualPolicy = make_visual_policy(
            observation_space, action_space, torch_generator(config.seed, STREAM_INIT),
            config=network)
        self.search = ParameterSearch(config, self.policy, ["head."],
                                      ("visual", {"config": network}), backend)
        encoder = self.policy.encoder
        action_dim = int(np.prod(action_space.shape))
        self.pi = PITrainer(encoder, action_dim, self.pi_config,
                            torch_generator(config.seed, STREAM_PI_INIT))
        self.replay = ReplayBuffer(
            self.replay_config.capacity_steps, self.pi_config.k, encoder.observation_shapes,
            action_dim, depth_keys=encoder.camera_keys,
            depth_format=self.replay_config.depth_format)

    @property
    def theta(self) -> np.ndarray:
        return self.search.theta

    def episodes_per_iteration(self) -> int:
        return 2 * self.config.ars.num_directions

    def collect(self, counters: Counters) -> tuple[np.ndarray, list[RolloutResult]]:
        """1. The head's N directions and their 2N rollouts, with the current phi."""
        offsets, specs = self.search.training_specs(counters.iteration)
        return offsets, self.search.run(specs)

    def update(self, counters: Counters,
               collected: tuple[np.ndarray, list[RolloutResult]]) -> IterationResult:
        offsets, results = collected
        # 2. the ARS step on the head, 3. the normaliser merge: the next rollouts and the PI
        # batches below use it
        metrics = self.search.step(offsets, results)
        # 4. the replay insert, 5. the PI steps
        t0 = time.perf_counter()
        added = self.add_trajectories(results)
        metrics.update(self.pi_steps(counters.iteration))
        pi_s = time.perf_counter() - t0
        metrics.update({
            "replay_episodes_added": float(added),
            "replay_steps": float(self.replay.num_steps),
            "replay_valid_starts": float(self.replay.num_valid_starts),
            "pi_steps_total": float(self.pi.num_steps),
        })
        return IterationResult(len(results), sum(r.steps for r in results), metrics,
                               {"pi_s": pi_s})

    def add_trajectories(self, results: Sequence[RolloutResult]) -> int:
        """Recorded rollouts into the replay buffer, in rollout order; returns how many."""
        added = 0
        keys = self.policy.encoder.observation_shapes
        for result in results:
            trajectory = result.trajectory
            if trajectory is None:
                continue
            stored = self.replay.add_episode(as_observation_dict(trajectory.observations, keys),
                                             trajectory.actions, trajectory.rewards)
            added += stored is not None
        return added

    def _normalize(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What the workers feed the network: the engine's frozen normalisation, if any."""
        if not self.search.normalize:
            return dict(obs)
        snapshot = self.search.normalizer.snapshot()
        if self.policy.flat_observation:  # the engine keeps a flat observation's statistics
            return as_observation_dict(np.asarray(snapshot(obs[PROPRIO_KEY]), np.float32))
        return {key: np.asarray(value, np.float32) for key, value in snapshot(dict(obs)).items()}

    def pi_steps(self, iteration: int) -> dict[str, float]:
        """The PI gradient steps of `iteration`; their mean losses (none before the buffer
        holds ``replay.min_valid_starts`` sub-trajectories)."""
        if self.replay.num_valid_starts < self.replay_config.min_valid_starts:
            return {}
        rng = stream_rng(self.config.seed, STREAM_PI_SAMPLE, iteration)
        totals: dict[str, float] = {}
        steps = self.pi_config.steps_per_iteration
        for _ in range(steps):
            batch = self.replay.sample(self.pi_config.batch_size, rng)
            batch["obs"] = self._normalize(batch["obs"])
            batch["next_obs"] = self._normalize(batch["next_obs"])
            for key, value in self.pi.step(batch).items():
                totals[key] = totals.get(key, 0.0) + value / steps
        return totals

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        return self.search.evaluate(env_seeds)

    def state_dict(self) -> dict[str, Any]:
        return {**self.search.state_dict(), "pi": self.pi.state_dict(),
                "replay": self.replay.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.search.load_state_dict(state)
        self.pi.load_state_dict(state["pi"])
        self.replay.load_state_dict(state["replay"])

    def start_from(self, network: dict[str, Any]) -> None:
        self.search.start_from(network)

    def close(self) -> None:
        self.search.close()


def make_piars(config: Config, backend: Backend | None = None) -> PIARS:
    return PIARS(config, backend)
