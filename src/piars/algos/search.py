"""ARS's state over a chosen set of a network's parameters, and the rollouts of one iteration.

`ParameterSearch` holds what ARS, end-to-end ARS and PI-ARS share: the network, the flat view
theta of the parameters ARS perturbs, the noise table, the observation normaliser (V2
variants), the optimiser, and the backend the rollouts run on. It names an iteration's
directions and environment seeds, sends the workers the current network, runs the specs, and
takes the ARS step on their returns (`step`: `piars.algos.ars.ars_update` on theta, then the
normaliser merge), the one update ARS, end-to-end ARS and PI-ARS all make.

Every random draw comes from a stream derived from (seed, iteration): the directions of
iteration i from (seed, DIRECTIONS, i), the environment of pair k from (seed, ENV, i, k), so a
resumed run repeats exactly what an uninterrupted one does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from torch import nn

from piars.algos.ars import (
    ars_update,
    cosine,
    make_optimizer,
    split_gradient_cosine,
    uses_normalization,
)
from piars.algos.interface import EvalEpisode
from piars.config import Config, resolve_top_directions
from piars.errors import ConfigError
from piars.nets.encoder import upgrade_network_state
from piars.normalization import ObservationNormalizer
from piars.runtime.backends import Backend, make_backend
from piars.runtime.noise import (
    STREAM_DIRECTIONS,
    STREAM_ENV,
    STREAM_RECORD,
    STREAM_TABLE,
    derive_seed,
    shared_noise_table,
    stream_rng,
)
from piars.runtime.policies import FlatParameters, load_policy_state, policy_state
from piars.runtime.rollout import Broadcast, RolloutResult, RolloutSpec, WorkerSpec

# Broadcast keys are unique within the learner process, even across searches sharing a backend.
_BROADCAST_KEYS = itertools.count(1)


def check_same_network(ours: Mapping[str, np.ndarray], theirs: Mapping[str, np.ndarray]
                       ) -> None:
    """``init_from``: refuse another run's network (`policy_state`) unless every entry has
    this run's name and shape; the one line names the first that differs."""
    for name in sorted(set(ours) | set(theirs)):
        have = np.shape(theirs[name]) if name in theirs else "missing"
        want = np.shape(ours[name]) if name in ours else "missing"
        if have != want:
            raise ConfigError(f"init_from: the network differs from this run's at {name!r} "
                              f"({have} there, {want} here; allowed: a run of the same "
                              "policy.name, policy.kwargs and observation)")


class ParameterSearch:
    """theta = the parameters of `policy` whose names start with one of `searched` (None: all).

    ``worker_policy`` is the (policy name, kwargs) a rollout worker builds the same network
    from (`piars.runtime.policies.make_policy`).
    """

    def __init__(self, config: Config, policy: nn.Module, searched: Sequence[str] | None,
                 worker_policy: tuple[str, dict[str, Any]], backend: Backend | None = None
                 ) -> None:
        a = config.ars
        self.config = config
        self.top = resolve_top_directions(a.variant, a.num_directions, a.top_directions)
        self.normalize = uses_normalization(a.variant)
        self.policy = policy
        self.flat = FlatParameters(policy, searched)
        self.theta = self.flat.get()
        self.noise_seed = derive_seed(config.seed, STREAM_TABLE)
        self.noise = shared_noise_table(a.noise_table_size, self.noise_seed)
        self.noise.check_dim(self.flat.size)
        self.normalizer = ObservationNormalizer(a.obs_clip)
        self.optimizer = make_optimizer(a.optimizer, a.step_size, a.adam_beta1, a.adam_beta2,
                                        a.adam_eps)
        c = config
        self.worker_spec = WorkerSpec(
            c.env.id, dict(c.env.kwargs), c.env.max_episode_steps, worker_policy[0],
            dict(worker_policy[1]), None if searched is None else tuple(searched),
            a.noise_table_size, self.noise_seed, c.seed, c.eval.max_episode_steps)
        self.last_step: np.ndarray | None = None  # theta's change in the latest step
        self._owns_backend = backend is None
        self.backend = backend

    # ------------------------------------------------------------ one iteration

    def training_specs(self, iteration: int) -> tuple[np.ndarray, list[RolloutSpec]]:
        """The N direction offsets of `iteration` and their 2N rollouts (+ then - per pair)."""
        a = self.config.ars
        seed = self.config.seed
        n = a.num_directions
        offsets = self.noise.sample_offsets(stream_rng(seed, STREAM_DIRECTIONS, iteration),
                                            self.flat.size, n)
        record = stream_rng(seed, STREAM_RECORD, iteration).random(2 * n) < a.record_fraction
        specs = []
        for i in range(n):
            env_seed = derive_seed(seed, STREAM_ENV, iteration, i)  # both signs, one course
            for j, sign in enumerate((1, -1)):
                specs.append(RolloutSpec(i, sign, int(offsets[i]), env_seed, True,
                                         bool(record[2 * i + j])))
        return offsets, specs

    def broadcast(self) -> Broadcast:
        """The current network (theta written into it) and normaliser, for the workers."""
        self.flat.set(self.theta)
        snapshot = self.normalizer.snapshot() if self.normalize else None
        a = self.config.ars
        return Broadcast(key=next(_BROADCAST_KEYS), policy_state=policy_state(self.policy),
                         theta=self.theta.copy(), noise_std=a.noise_std,
                         reward_shift=a.reward_shift, normalizer=snapshot)

    def run(self, specs: Sequence[RolloutSpec]) -> list[RolloutResult]:
        """The rollouts of `specs` with the current network, in the order of the specs."""
        if self.backend is None:
            b = self.config.backend
            self.backend = make_backend(b.name, self.worker_spec, b.workers, b.ray_address)
        return self.backend.run(self.broadcast(), specs)

    def step(self, offsets: np.ndarray, results: Sequence[RolloutResult]) -> dict[str, float]:
        """The ARS step on the rollouts of `training_specs` (pairs +, - in spec order): theta
        moves along the top directions, then the rollouts' observation statistics join the
        normaliser (V2), so the next rollouts use both. Returns the training metrics."""
        returns = np.array([r.ret for r in results]).reshape(-1, 2)  # (N, [+, -])
        theta, stats = ars_update(self.theta, returns[:, 0], returns[:, 1], offsets,
                                  self.noise, self.optimizer, self.top)
        # How much of the step is signal: two half estimates' agreement, and the step's
        # agreement with the previous one (a random walk gives about 0 for both).
        split = split_gradient_cosine(returns[:, 0], returns[:, 1], offsets, self.noise,
                                      self.flat.size, self.top)
        step = theta - self.theta
        previous = self.last_step
        self.last_step = step
        self.set_theta(theta)
        self.merge_normalizer(results)
        raw = np.array([r.raw_return for r in results])
        return {"return_mean": float(raw.mean()), "return_max": float(raw.max()),
                "return_std": float(raw.std()), "return_used_std": stats.return_std,
                "grad_norm": stats.grad_norm, "theta_norm": stats.theta_norm,
                "grad_split_cosine": split,
                "step_cosine": math.nan if previous is None else cosine(step, previous)}

    def set_theta(self, theta: np.ndarray) -> None:
        self.theta = theta
        self.flat.set(theta)

    def merge_normalizer(self, results: Sequence[RolloutResult]) -> None:
        """V2: the observation statistics of the rollouts, merged in rollout order."""
        if self.normalize:
            self.normalizer.merge(r.obs_moments for r in results if r.obs_moments is not None)

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        specs = [RolloutSpec(k, 0, -1, seed, train=False) for k, seed in enumerate(env_seeds)]
        return [EvalEpisode(r.spec.env_seed, r.raw_return, r.steps, r.success, r.distance_m)
                for r in self.run(specs)]

    # ------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {"theta": self.theta.copy(), "policy": policy_state(self.policy),
                "normalizer": self.normalizer.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "last_step": None if self.last_step is None else self.last_step.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_policy_state(self.policy, state["policy"])
        self.set_theta(np.asarray(state["theta"], np.float64).copy())
        self.normalizer.load_state_dict(state["normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        last = state.get("last_step")  # absent in older checkpoints: the first step_cosine NaN
        self.last_step = None if last is None else np.asarray(last, np.float64).copy()

    def start_from(self, network: dict[str, Any]) -> None:
        """Another run's network (its `policy_state`) and normaliser as the starting point:
        theta is read back from the loaded network; the optimiser starts afresh."""
        theirs = upgrade_network_state(self.policy, network["policy"])  # of an earlier piars
        check_same_network(policy_state(self.policy), theirs)
        load_policy_state(self.policy, theirs)
        self.set_theta(self.flat.get())
        if self.normalize and network.get("normalizer") is not None:
            self.normalizer.load_state_dict(network["normalizer"])

    def close(self) -> None:
        if self.backend is not None and self._owns_backend:
            self.backend.close()
            self.backend = None
