"""The one loader of a run folder's trained policy, for eval, render, export and deploy.

`load_trained_policy` reads ``RUN_DIR/config.yaml`` and the latest checkpoint (or a chosen
one), rebuilds the network, and returns it with the ARS engine's frozen observation normaliser
(V2 variants), so that `TrainedPolicy.act` acts exactly as the training rollouts did.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from piars.algorithm_registry import ALGORITHMS
from piars.algos.ars import uses_normalization
from piars.algos.ars_algorithm import search_network_config
from piars.config import Config, parse_config, read_yaml
from piars.errors import CheckpointError, ConfigError
from piars.experiment.checkpoint import list_checkpoints, load_checkpoint
from piars.nets.policy import make_visual_policy
from piars.normalization import NormalizerSnapshot, ObservationNormalizer
from piars.runtime.policies import actor_for, load_policy_state, make_policy
from piars.runtime.rollout import make_env

# Algorithms whose policy is the paper's network with the engine's normaliser outside it
# (searched by ARS, or trained by DAgger).
VISUAL_SEARCH_ALGOS = ("piars", "ars_e2e", "dagger")
# The algorithms whose checkpoints hold such a network, the ones that can also start from
# another such run's network (`initial_network`).
INIT_FROM_ALGOS = ("ars", "ars_e2e", "piars", "dagger")
# Algorithms that always normalise with the engine's normaliser (they have no ars section).
ENGINE_NORMALIZED_ALGOS = ("dagger",)


def engine_normalizes(cfg: Config) -> bool:
    """Whether a run's rollouts fed the network through the engine's observation normaliser."""
    return cfg.algo in ENGINE_NORMALIZED_ALGOS or uses_normalization(cfg.ars.variant)


def initial_network(run_dir: Path | str, algo: str) -> dict[str, Any]:
    """What ``init_from=RUN_DIR`` starts a run of `algo` from: the network (``policy``) and the
    ARS observation normaliser (``normalizer``, None without one) of RUN_DIR's newest
    checkpoint. One-line errors name init_from."""
    if algo not in INIT_FROM_ALGOS:
        raise ConfigError(f"init_from is not supported by algo={algo} "
                          f"(allowed: {', '.join(INIT_FROM_ALGOS)})")
    try:
        source = read_run_config(run_dir)
        found = list_checkpoints(Path(run_dir) / "checkpoints")
        if not found:
            raise CheckpointError(f"no checkpoint in {str(Path(run_dir) / 'checkpoints')!r}")
        iteration, checkpoint = found[-1]
        state = load_checkpoint(checkpoint)["state"]["algorithm"]
    except (ConfigError, CheckpointError) as exc:
        raise ConfigError(f"init_from={str(run_dir)!r}: {exc}") from None
    if "policy" not in state:
        raise ConfigError(f"init_from={str(run_dir)!r}: algo={source.algo} keeps no network "
                          f"to start from (allowed: a run of {', '.join(INIT_FROM_ALGOS)})")
    normalizer = state.get("normalizer") if engine_normalizes(source) else None
    return {"policy": state["policy"], "normalizer": normalizer, "algo": source.algo,
            "env_id": source.env.id, "checkpoint": str(checkpoint), "iteration": iteration}


def read_run_config(run_dir: Path | str) -> Config:
    """The `Config` of a run folder, also for algorithms this process has not registered."""
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"RUN_DIR {str(run_dir)!r}: not a run folder ({str(path)!r} is missing)")
    data = read_yaml(path)
    algo = data.get("algo", Config.algo)
    if algo in ALGORITHMS:
        return parse_config(data)
    # an unregistered algorithm: parse the common sections only; its own are not needed here
    core = {k: v for k, v in data.items() if k in Config.__dataclass_fields__ and k != "extra"}
    cfg = parse_config({**core, "algo": "ars"})
    cfg.algo = str(algo)
    return cfg


def _build_network(cfg: Config, observation_space: Any, action_space: Any) -> nn.Module:
    generator = torch.Generator().manual_seed(0)  # every weight is overwritten by the checkpoint
    if cfg.algo in VISUAL_SEARCH_ALGOS:
        return make_visual_policy(observation_space, action_space, generator,
                                  config=search_network_config(cfg))
    return make_policy(cfg.policy.name, cfg.policy.kwargs, observation_space, action_space,
                       generator)


@dataclass
class TrainedPolicy:
    """A run folder's policy as its training rollouts used it: frozen normaliser, then network."""

    network: nn.Module
    snapshot: NormalizerSnapshot | None  # None for the V1 variants
    config: Config
    run_dir: Path
    checkpoint: Path
    iteration: int
    observation_space: Any
    action_space: Any
    camera_configs: dict[str, Any] = field(default_factory=dict)  # key -> DepthCameraConfig
    policy_dt_s: float = 0.05

    def __post_init__(self) -> None:
        self._act = actor_for(self.network)

    def act(self, obs: Any) -> np.ndarray:
        """One unbatched observation of the environment -> its action (the rollout code path)."""
        return np.asarray(self._act(self.snapshot(obs) if self.snapshot is not None else obs))

    def __call__(self, obs: Any) -> np.ndarray:
        return self.act(obs)

    @property
    def env_id(self) -> str:
        return self.config.env.id


def make_policy_env(env_id: str, kwargs: Mapping[str, Any], max_episode_steps: int | None,
                    trained_env_id: str) -> gym.Env:
    """`make_env` for a trained policy. On the id it was trained on, Gymnasium's "is out of
    date" warning for an older version (-v0: the first camera layout) is silenced: that
    version is the policy's own, and a newer one would give it other images."""
    with warnings.catch_warnings():
        if env_id == trained_env_id:
            warnings.filterwarnings("ignore", message=".*is out of date",
                                    category=DeprecationWarning)
        return make_env(env_id, kwargs, max_episode_steps)


def load_trained_policy(run_dir: Path | str, checkpoint: Path | str | None = None
                        ) -> TrainedPolicy:
    """The policy of the latest checkpoint in ``RUN_DIR/checkpoints`` (or of ``checkpoint``)."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    if checkpoint is None:
        found = list_checkpoints(run_dir / "checkpoints")
        if not found:
            raise CheckpointError(f"RUN_DIR {str(run_dir)!r}: no checkpoint in "
                                  f"{str(run_dir / 'checkpoints')!r} (train it first)")
        checkpoint = found[-1][1]
    payload = load_checkpoint(Path(checkpoint))
    state = payload["state"]["algorithm"]
    if "policy" not in state:
        raise CheckpointError(f"checkpoint {str(checkpoint)!r}: algo={cfg.algo} keeps no "
                              f"searched policy (allowed: {', '.join(INIT_FROM_ALGOS)})")
    probe = make_policy_env(cfg.env.id, cfg.env.kwargs, cfg.env.max_episode_steps, cfg.env.id)
    try:
        observation_space, action_space = probe.observation_space, probe.action_space
        base = probe.unwrapped
        cameras = {cam.name: cam.config for cam in getattr(base, "cameras", ())
                   if hasattr(cam, "config")}
        dt = float(getattr(getattr(base, "config", None), "policy_dt_s", 0.05))
    finally:
        probe.close()
    network = _build_network(cfg, observation_space, action_space)
    load_policy_state(network, state["policy"])
    network.eval()
    snapshot = None
    if engine_normalizes(cfg):
        normalizer = ObservationNormalizer()
        normalizer.load_state_dict(state["normalizer"])
        snapshot = normalizer.snapshot()
    return TrainedPolicy(network, snapshot, cfg, run_dir, Path(checkpoint),
                         int(payload["iteration"]), observation_space, action_space, cameras, dt)
