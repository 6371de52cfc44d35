"""SAC and PI-SAC as algorithm objects: environment steps, updates and evaluation episodes.

One iteration collects whole episodes until at least ``sac.steps_per_iteration`` environment
steps have been taken, with ``sac.gradient_steps`` updates every ``sac.train_freq`` steps once
``sac.learning_starts`` steps have passed and the buffer holds a transition. An episode enters
the replay buffer (and the encoder's observation normaliser) when it ends, because the buffer
stores whole episodes. Iterations end at episode boundaries, so a checkpoint never holds a
half-finished episode: episode e starts with ``env.reset(seed=derive_seed(seed, ENV, e))``, and
every random draw of iteration i comes from streams derived from (seed, i), so a resumed run
repeats exactly what an uninterrupted one does.

Rollouts run in the learner process on one environment (SAC is sequential); the ``backend``
section is accepted and not used. The metrics keep the ARS names (``return_mean``/``max``/
``std`` of the training episodes that ended in the iteration), so the two compare.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from piars.algos.interface import Counters, EvalEpisode, IterationResult
from piars.algos.pi import PIConfig
from piars.algos.sac import SACAgent, SACConfig
from piars.config import Config
from piars.nets.encoder import as_observation_dict
from piars.nets.policy import observation_shapes, visual_policy_config
from piars.runtime.episodes import run_episode
from piars.runtime.noise import STREAM_ENV, STREAM_INIT, derive_seed, stream_rng, torch_generator
from piars.runtime.replay import ReplayConfig, TransitionReplay, stack_observations
from piars.runtime.rollout import make_env

# Seed streams of this module (the engine uses 0-5, PI-ARS 101-102).
STREAM_SAC_ACT = 111
STREAM_SAC_UPDATE = 112
STREAM_SAC_SAMPLE = 113
STREAM_SAC_WARMUP = 114
STREAM_SAC_PI_INIT = 115


class SAC:
    """SAC with the paper's network (phi shared by actor and critics, actor gradients stopped);
    with a ``pi`` section, PI-SAC (the PI losses on the shared encoder)."""

    curve_labels = ("training episodes, stochastic policy (mean +- std)",
                    "deterministic policy (evaluation)")

    def __init__(self, config: Config, use_pi: bool) -> None:
        self.name = self.label = "pisac" if use_pi else "sac"
        self.config = config
        self.pi_config: PIConfig | None = config.pi if use_pi else None
        self.sac_config: SACConfig = config.sac
        self.replay_config: ReplayConfig = config.replay
        network = visual_policy_config(config.policy.name, config.policy.kwargs, config.algo)

        self.env = make_env(config.env.id, config.env.kwargs, config.env.max_episode_steps)
        self.eval_env = None
        shapes, _ = observation_shapes(self.env.observation_space)
        self.agent = SACAgent(shapes, self.env.action_space, self.sac_config, network,
                              torch_generator(config.seed, STREAM_INIT), self.pi_config,
                              torch_generator(config.seed, STREAM_SAC_PI_INIT))
        k = self.pi_config.k if self.pi_config is not None else 1
        encoder = self.agent.encoder
        self.replay = TransitionReplay(
            self.replay_config.capacity_steps, k, encoder.observation_shapes,
            self.agent.action_dim, depth_keys=encoder.camera_keys,
            depth_format=self.replay_config.depth_format)

    def episodes_per_iteration(self) -> int:
        return 0  # whole episodes until steps_per_iteration steps: not known in advance

    def _obs(self, obs: Any) -> dict[str, np.ndarray]:
        keys = self.agent.encoder.observation_shapes
        return {key: np.asarray(value, np.float32)
                for key, value in as_observation_dict(obs, keys).items()}

    # ------------------------------------------------------------ one iteration

    def collect(self, counters: Counters) -> None:
        """Nothing: SAC's environment steps and updates interleave, all in `update`."""
        del counters

    def update(self, counters: Counters, collected: None = None) -> IterationResult:
        """Whole episodes until ``sac.steps_per_iteration`` steps, with their updates."""
        del collected
        t0 = time.perf_counter()
        it, seed = counters.iteration, self.config.seed
        rng = stream_rng(seed, STREAM_SAC_SAMPLE, it)
        warmup = stream_rng(seed, STREAM_SAC_WARMUP, it)
        act_generator = torch_generator(seed, STREAM_SAC_ACT, it)
        update_generator = torch_generator(seed, STREAM_SAC_UPDATE, it)
        totals: dict[str, float] = {}
        counts: dict[str, int] = {}
        returns, lengths = [], []
        episode, env_steps = counters.episodes, counters.env_steps
        update_s = 0.0
        while sum(lengths) < self.sac_config.steps_per_iteration:
            ret, length, seconds = self._episode(episode, env_steps, rng, warmup, act_generator,
                                                 update_generator, totals, counts)
            returns.append(ret)
            lengths.append(length)
            episode += 1
            env_steps += length
            update_s += seconds
        t1 = time.perf_counter()
        rets = np.asarray(returns)
        metrics: dict[str, float] = {
            "return_mean": float(rets.mean()), "return_max": float(rets.max()),
            "return_std": float(rets.std()), "episode_length_mean": float(np.mean(lengths)),
            "gradient_steps_total": float(self.agent.gradient_steps),
            "replay_steps": float(self.replay.num_steps),
        }
        metrics.update({key: totals[key] / counts[key] for key in totals})
        collected = sum(lengths)
        return IterationResult(len(returns), collected, metrics, {
            "rollout_s": (t1 - t0) - update_s, "learner_s": update_s,
            "steps_per_s": collected / (t1 - t0) if t1 > t0 else float("nan")})

    def _episode(self, episode: int, env_steps: int, rng: np.random.Generator,
                 warmup: np.random.Generator, act_generator: torch.Generator,
                 update_generator: torch.Generator, totals: dict[str, float],
                 counts: dict[str, int]) -> tuple[float, int, float]:
        """Training episode `episode` with its updates; returns (return, steps, seconds
        updating). `env_steps` counts the steps taken before it."""
        c = self.sac_config
        raw, _ = self.env.reset(seed=derive_seed(self.config.seed, STREAM_ENV, episode))
        obs = self._obs(raw)
        observations, actions, rewards = [obs], [], []
        update_s = 0.0
        terminated = False
        while True:
            if env_steps < c.learning_starts:
                action = warmup.uniform(-1.0, 1.0, self.agent.action_dim).astype(np.float32)
            else:
                action = self.agent.act(obs, act_generator)
            raw, reward, terminated, truncated, _ = self.env.step(self.agent.to_env(action))
            obs = self._obs(raw)
            observations.append(obs)
            actions.append(action)
            rewards.append(float(reward))
            env_steps += 1
            if (env_steps >= c.learning_starts and env_steps % c.train_freq == 0
                    and self.replay.num_transitions > 0):
                t0 = time.perf_counter()
                for _ in range(c.gradient_steps):
                    for key, value in self._gradient_step(rng, update_generator).items():
                        totals[key] = totals.get(key, 0.0) + value
                        counts[key] = counts.get(key, 0) + 1
                update_s += time.perf_counter() - t0
            if terminated or truncated:
                break
        stacked = stack_observations(observations)
        if self.agent.encoder.normalize:
            self.agent.encoder.normalizer.update(stacked)
        self.replay.add_episode(stacked, np.stack(actions), np.asarray(rewards, np.float32),
                                terminated=bool(terminated))
        return float(np.sum(rewards)), len(rewards), update_s

    def _gradient_step(self, rng: np.random.Generator, generator: torch.Generator
                       ) -> dict[str, float]:
        batch = self.replay.sample_transitions(self.sac_config.batch_size, rng)
        pi_batch = None
        if (self.pi_config is not None and self.agent.wants_pi_step()
                and self.replay.num_valid_starts >= self.replay_config.min_valid_starts):
            pi_batch = self.replay.sample(self.pi_config.batch_size, rng)
        return self.agent.update(batch, generator, pi_batch)

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        """One episode of the deterministic policy per seed."""
        if self.eval_env is None:
            c = self.config.env
            horizon = self.config.eval.max_episode_steps
            self.eval_env = make_env(c.id, c.kwargs,
                                     c.max_episode_steps if horizon is None else horizon)
        def act(raw: Any) -> np.ndarray:
            return self.agent.to_env(self.agent.act(self._obs(raw), deterministic=True))

        episodes = [run_episode(self.eval_env, act, seed) for seed in env_seeds]
        return [EvalEpisode(e.seed, e.episode_return, e.steps, e.success, e.distance_m)
                for e in episodes]

    # ------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {"agent": self.agent.state_dict(), "replay": self.replay.state_dict()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.agent.load_state_dict(state["agent"])
        self.replay.load_state_dict(state["replay"])

    def close(self) -> None:
        for env in (self.env, self.eval_env):
            if env is not None:
                env.close()
        self.eval_env = None


def make_sac(config: Config, backend: object | None = None) -> SAC:
    del backend  # SAC steps one environment in this process
    return SAC(config, use_pi=False)


def make_pisac(config: Config, backend: object | None = None) -> SAC:
    del backend
    return SAC(config, use_pi=True)
