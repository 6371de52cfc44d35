"""PI-ARS (paper Algorithm 1) and the end-to-end ARS baseline, on top of the ARS engine.

Both use the paper's network (`piars.nets.policy.VisualPolicy`: encoder phi + head theta) and
the engine's loop (`ARSTrainer`): the engine broadcasts the full policy state each iteration, so
the workers always roll out with the current phi.

PI-ARS, one iteration:
1. one ARS step on the head theta only (the rollouts use the phi current at the start of the
   iteration), the observation normaliser merged as in ARS V2;
2. the recorded trajectories (``ars.record_fraction`` of the training rollouts; 1 in the paper)
   go into the replay buffer;
3. ``pi.steps_per_iteration`` (2) PI gradient steps on phi and the auxiliary networks, on
   batches normalised with the statistics the next rollouts will use.

``ars_e2e``: ARS over every parameter of the same network (about 611k), no PI, no replay.

Observation normalisation is the engine's (V2 variants normalise in the workers), so the
network itself is built without its internal normaliser. Every random draw comes from a stream
derived from the run seed: PI batches of iteration i from (seed, STREAM_PI_SAMPLE, i), the
auxiliary networks from (seed, STREAM_PI_INIT); a resumed run therefore repeats exactly what an
uninterrupted one does. Checkpoints add the PI state (encoder, auxiliary networks, Adam) and
the replay buffer to the engine's (policy, theta, normaliser, ARS optimiser, counters).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from piars.algos.ars_trainer import ARSTrainer
from piars.algos.pi import PIConfig, PITrainer
from piars.config import Config
from piars.errors import ConfigError
from piars.nets.encoder import PROPRIO_KEY
from piars.nets.policy import (
    VisualPolicy,
    VisualPolicyConfig,
    make_visual_policy,
    visual_policy_config,
)
from piars.runtime.backends import Backend
from piars.runtime.noise import derive_seed, stream_rng
from piars.runtime.replay import DEPTH_FORMATS, ReplayBuffer
from piars.runtime.rollout import RolloutResult, WorkerSpec

# Seed streams of this module; far from the engine's small numbers so they never collide.
STREAM_PI_INIT = 101
STREAM_PI_SAMPLE = 102

POLICY_NAME = "visual"


@dataclass
class ReplayConfig:
    """The replay buffer of ES rollouts (config section ``replay``)."""

    capacity_steps: int = 100_000      # stored observations; 336 MB with two 24x32 cameras
    depth_format: str = "uint16_mm"    # uint16_mm, float16 or float32
    min_valid_starts: int = 1          # PI steps wait until the buffer holds this many starts

    def validate(self) -> None:
        if int(self.capacity_steps) < 2:
            raise ConfigError(f"replay.capacity_steps: must be >= 2, got {self.capacity_steps}")
        if self.depth_format not in DEPTH_FORMATS:
            raise ConfigError(f"replay.depth_format: {self.depth_format!r}; allowed: "
                              f"{', '.join(DEPTH_FORMATS)}")
        if int(self.min_valid_starts) < 1:
            raise ConfigError(f"replay.min_valid_starts: must be >= 1, "
                              f"got {self.min_valid_starts}")


def _network_config(config: Config) -> VisualPolicyConfig:
    # The engine normalises observations (V2 variants); the network must not do it again.
    return visual_policy_config(config.policy.name, config.policy.kwargs, config.algo,
                                normalize_observations=False)


class _VisualPolicyTrainer(ARSTrainer):
    """ARS over a chosen part of the paper's network."""

    search_subset = "all"

    def __init__(self, config: Config, run_dir: Path | str | None = None,
                 backend: Backend | None = None) -> None:
        self.network_config = _network_config(config)
        super().__init__(config, run_dir, backend)
        self.policy: VisualPolicy

    def build_policy(self, generator: torch.Generator) -> nn.Module:
        return make_visual_policy(self.observation_space, self.action_space, generator,
                                  config=self.network_config)

    def searched_prefixes(self) -> list[str] | None:
        return ["head."] if self.search_subset == "head" else None

    def worker_spec(self) -> WorkerSpec:
        searched = self.searched_prefixes()
        return dataclasses.replace(
            super().worker_spec(), policy_name=POLICY_NAME,
            policy_kwargs={"config": self.network_config},
            searched=None if searched is None else tuple(searched))

    def _title(self) -> str:
        return f"{self.algo} on {self.cfg.env.id} (seed {self.cfg.seed})"


class EndToEndARSTrainer(_VisualPolicyTrainer):
    """The end-to-end baseline: ARS searches phi and the head together, no PI."""

    algo = "ars_e2e"
    search_subset = "all"


class PIARSTrainer(_VisualPolicyTrainer):
    """ARS on the head, PI on the encoder, alternating (1 ARS step, then 2 PI steps)."""

    algo = "piars"
    search_subset = "head"

    def __init__(self, config: Config, run_dir: Path | str | None = None,
                 backend: Backend | None = None) -> None:
        self.pi_config: PIConfig = config.extra.get("pi") or PIConfig()
        self.replay_config: ReplayConfig = config.extra.get("replay") or ReplayConfig()
        self.pi_config.validate()
        self.replay_config.validate()
        if not config.ars.record_fraction > 0:
            raise ConfigError(f"ars.record_fraction={config.ars.record_fraction}: algo=piars "
                              "trains phi on recorded rollouts, so it must be in (0, 1] "
                              "(the paper records all: 1)")
        super().__init__(config, run_dir, backend)
        encoder = self.policy.encoder
        self.flat_observation = self.policy.flat_observation
        self.action_dim = int(np.prod(self.action_space.shape))
        generator = torch.Generator().manual_seed(derive_seed(config.seed, STREAM_PI_INIT))
        self.pi = PITrainer(encoder, self.action_dim, self.pi_config, generator)
        self.replay = ReplayBuffer(
            self.replay_config.capacity_steps, self.pi_config.k, encoder.observation_shapes,
            self.action_dim, depth_keys=encoder.camera_keys,
            depth_format=self.replay_config.depth_format)
        self.pi_wall_s = 0.0

    # ------------------------------------------------------------ observations

    def _as_dict(self, observations: np.ndarray | Mapping[str, np.ndarray]) -> dict[str, Any]:
        if self.flat_observation:
            return {PROPRIO_KEY: np.asarray(observations)}
        keys = self.policy.encoder.observation_shapes
        return {key: observations[key] for key in keys}

    def _normalize(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What the workers feed the network: the engine's frozen normalisation, if any."""
        if not self.normalize:
            return dict(obs)
        snapshot = self.normalizer.snapshot()
        if self.flat_observation:
            return {PROPRIO_KEY: np.asarray(snapshot(obs[PROPRIO_KEY]), np.float32)}
        normalised = snapshot(dict(obs))
        return {key: np.asarray(value, np.float32) for key, value in normalised.items()}

    # ------------------------------------------------------------ the PI half

    def add_trajectories(self, results: Sequence[RolloutResult]) -> int:
        """Recorded rollouts into the replay buffer, in rollout order; returns how many."""
        added = 0
        for result in results:
            trajectory = result.trajectory
            if trajectory is None:
                continue
            stored = self.replay.add_episode(self._as_dict(trajectory.observations),
                                             trajectory.actions, trajectory.rewards)
            added += stored is not None
        return added

    def pi_steps(self, iteration: int) -> dict[str, float]:
        if self.replay.num_valid_starts < self.replay_config.min_valid_starts:
            return {}
        rng = stream_rng(self.cfg.seed, STREAM_PI_SAMPLE, iteration)
        totals: dict[str, float] = {}
        steps = self.pi_config.steps_per_iteration
        for _ in range(steps):
            batch = self.replay.sample(self.pi_config.batch_size, rng)
            batch["obs"] = self._normalize(batch["obs"])
            batch["next_obs"] = self._normalize(batch["next_obs"])
            for key, value in self.pi.step(batch).items():
                totals[key] = totals.get(key, 0.0) + value / steps
        return totals

    def after_rollouts(self, iteration: int, results: Sequence[RolloutResult]) -> dict[str, float]:
        t0 = time.perf_counter()
        added = self.add_trajectories(results)
        row = self.pi_steps(iteration)
        elapsed = time.perf_counter() - t0
        self.pi_wall_s += elapsed
        row.update({
            "replay_episodes_added": float(added),
            "replay_steps": float(self.replay.num_steps),
            "replay_valid_starts": float(self.replay.num_valid_starts),
            "pi_steps_total": float(self.pi.num_steps),
            "pi_s": elapsed,
        })
        return row

    # ------------------------------------------------------------ checkpoints

    def extra_state(self) -> dict[str, Any]:
        return {"pi": self.pi.state_dict(), "replay": self.replay.state_dict(),
                "pi_wall_s": self.pi_wall_s}

    def load_extra_state(self, state: dict[str, Any]) -> None:
        self.pi.load_state_dict(state["pi"])
        self.replay.load_state_dict(state["replay"])
        self.pi_wall_s = float(state["pi_wall_s"])
