"""One rollout worker: an environment, a policy and the noise table, built once per process.

The learner sends a `Broadcast` once per iteration (the full policy state, the searched flat
parameters theta, the frozen normaliser) and then `RolloutSpec`s, each naming a direction by its
noise offset and sign plus the environment seed. A rollout depends on nothing else, so any worker
may run any spec and the results are the same.

A worker built with a ``teacher`` (DAgger, `piars.algos.dagger`) also runs teacher rollouts: a
spec with a ``beta`` asks the teacher, which reads the worker's environment (ground truth), for
its action at every step, executes it with probability ``beta`` (else the policy's), and
returns the teacher's actions as labels with the trajectory.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import piars.envs  # noqa: F401  (registers the piars environment ids in this process)
from piars.env_kwargs import episode_steps
from piars.envs.oracle import OracleParams
from piars.errors import ConfigError
from piars.moments import Moments
from piars.normalization import MomentsCollector, NormalizerSnapshot
from piars.plugins import resolve
from piars.runtime.episodes import episode_outcome
from piars.runtime.noise import STREAM_INIT, derive_seed, shared_noise_table
from piars.runtime.policies import (
    FlatParameters,
    actor_for,
    load_policy_state,
    make_policy,
)
from piars.runtime.threads import limit_threads

Observation = np.ndarray | Mapping[str, np.ndarray]


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a worker needs to build its environment and policy (sent once)."""

    env_id: str
    env_kwargs: dict[str, Any]
    max_episode_steps: int
    policy_name: str
    policy_kwargs: dict[str, Any]
    searched: tuple[str, ...] | None
    noise_table_size: int
    noise_seed: int
    run_seed: int
    # Horizon of the evaluation rollouts (train=False); None: max_episode_steps.
    eval_max_episode_steps: int | None = None
    # A name in TEACHERS: the teacher of the specs with a beta (DAgger); None: no teacher.
    teacher: str | None = None
    # How far inside an edge the teacher's toe lands (OracleParams.safety_margin_m); None:
    # the teacher's default.
    teacher_safety_margin_m: float | None = None


@dataclass(frozen=True)
class Broadcast:
    """Per-iteration state, shipped once per worker per iteration."""

    key: int                                  # unique per broadcast, for worker-side caching
    policy_state: dict[str, np.ndarray]       # full state: the parts ARS does not search too
    theta: np.ndarray                         # searched parameters, float64
    noise_std: float
    reward_shift: float = 0.0
    normalizer: NormalizerSnapshot | None = None


@dataclass(frozen=True)
class RolloutSpec:
    index: int            # direction index (training) or episode index (evaluation)
    sign: int             # +1 / -1 perturbation, 0 for the unperturbed policy
    noise_offset: int     # offset of the direction in the noise table, -1 when sign is 0
    env_seed: int
    train: bool = True    # training rollouts shift rewards and collect normaliser statistics
    record: bool = False  # return the whole trajectory
    # A teacher rollout (needs record): the teacher labels every step and acts with this
    # probability, drawn per step from numpy's generator seeded with mix_seed.
    beta: float | None = None
    mix_seed: int = 0


@dataclass
class Trajectory:
    """A recorded episode: raw (unnormalised) observations, T+1 of them, and T transitions."""

    observations: np.ndarray | dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray        # unshifted environment rewards
    terminated: np.ndarray     # bool per step
    truncated: bool            # whether the episode ended on the time limit
    # Teacher rollouts only: the teacher's action at each of the T observations, the legs
    # that lift off during each step (bool (T, 4), FR FL RR RL), and whether it acted.
    labels: np.ndarray | None = None
    lifting: np.ndarray | None = None
    teacher_acted: np.ndarray | None = None


@dataclass
class RolloutResult:
    spec: RolloutSpec
    ret: float                 # sum of rewards minus reward_shift per step (training returns)
    raw_return: float          # sum of environment rewards
    steps: int
    obs_moments: dict[str, Moments] | None = None
    trajectory: Trajectory | None = field(default=None, repr=False)
    # The env's info["success"] at the episode's end (course crossed, goal reached); None
    # where the env reports no success (the MuJoCo benchmarks).
    success: bool | None = None
    distance_m: float | None = None  # info["distance_travelled_m"] at the end, where reported


def success_rate(flags: Sequence[bool | None]) -> float:
    """Share of episodes that succeeded; NaN if the env reports no success signal."""
    known = [bool(f) for f in flags if f is not None]
    return float(np.mean(known)) if known else float("nan")


# Teachers a worker can hold: name -> "module:class"; a class built without arguments (or with
# its OracleParams), with
# ``act(env) -> action`` (normalised, reading the env itself) and ``lifting_legs`` (bool (4,):
# the legs that lift off during the step of the latest act).
TEACHERS = {
    "oracle": "piars.envs.oracle:SteppingStoneOracle",
    "sensor_limited": "piars.envs.oracle:SensorLimitedOracle",
}


def make_teacher(name: str, safety_margin_m: float | None = None) -> Any:
    """The teacher called ``name``, its toes ``safety_margin_m`` inside an edge (None: its
    default)."""
    if name not in TEACHERS:
        raise ConfigError(f"dagger.teacher={name!r} is unknown (allowed: {', '.join(TEACHERS)})")
    teacher_class = resolve(TEACHERS[name], f"dagger.teacher={name!r}")
    if safety_margin_m is None:
        return teacher_class()
    return teacher_class(OracleParams(safety_margin_m=safety_margin_m))


def make_env(env_id: str, kwargs: Mapping[str, Any], max_episode_steps: int | None
             ) -> gym.Env:
    horizon = episode_steps(env_id, kwargs, max_episode_steps)
    return gym.make(env_id, max_episode_steps=horizon, **dict(kwargs))


def _stack(observations: Sequence[Observation]) -> np.ndarray | dict[str, np.ndarray]:
    if isinstance(observations[0], Mapping):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack(observations)


class RolloutWorker:
    """Runs rollouts for the learner; one per process (or the learner itself when serial)."""

    def __init__(self, spec: WorkerSpec) -> None:
        limit_threads()
        self.spec = spec
        self.env = make_env(spec.env_id, spec.env_kwargs, spec.max_episode_steps)
        generator = torch.Generator().manual_seed(derive_seed(spec.run_seed, STREAM_INIT))
        self.policy = make_policy(spec.policy_name, spec.policy_kwargs,
                                  self.env.observation_space, self.env.action_space, generator)
        self.flat = FlatParameters(self.policy, spec.searched)
        self.noise = shared_noise_table(spec.noise_table_size, spec.noise_seed)
        self.noise.check_dim(self.flat.size)
        self.act = actor_for(self.policy)
        self.broadcast: Broadcast | None = None
        self._eval_env: gym.Env | None = None  # built at the first evaluation of its horizon

    def _env_for(self, spec: RolloutSpec) -> gym.Env:
        horizon = self.spec.eval_max_episode_steps
        if spec.train or horizon is None or horizon == self.spec.max_episode_steps:
            return self.env
        if self._eval_env is None:
            self._eval_env = make_env(self.spec.env_id, self.spec.env_kwargs, horizon)
        return self._eval_env

    def set_broadcast(self, broadcast: Broadcast) -> None:
        load_policy_state(self.policy, broadcast.policy_state)
        self.broadcast = broadcast

    def run(self, specs: Sequence[RolloutSpec]) -> list[RolloutResult]:
        return [self.rollout(s) for s in specs]

    def rollout(self, spec: RolloutSpec) -> RolloutResult:
        b = self.broadcast
        if b is None:
            raise RuntimeError("rollout before the first broadcast")
        if spec.sign == 0:
            theta = b.theta
        else:
            direction = self.noise.get(spec.noise_offset, self.flat.size).astype(np.float64)
            theta = b.theta + (spec.sign * b.noise_std) * direction
        self.flat.set(theta)
        normalize = b.normalizer
        collector = MomentsCollector() if spec.train and normalize is not None else None
        shift = b.reward_shift if spec.train else 0.0

        env = self._env_for(spec)
        teacher = mix = None
        if spec.beta is not None:
            if self.spec.teacher is None or not spec.record:
                raise ValueError("a rollout with a beta needs a worker with a teacher and "
                                 "record=True")
            # a fresh teacher per episode: nothing it caches carries over from another course,
            # so the labels do not depend on which worker ran which episode before
            teacher = make_teacher(self.spec.teacher, self.spec.teacher_safety_margin_m)
            mix = np.random.default_rng(spec.mix_seed)
        labels, lifting, acted = [], [], []
        obs, _ = env.reset(seed=spec.env_seed)
        observations, actions, rewards, terminals = [obs], [], [], []
        total = raw = 0.0
        steps = 0
        truncated = False
        while True:
            if collector is not None:
                collector.add(obs)
            if teacher is not None:
                label = np.asarray(teacher.act(env), np.float32)
                labels.append(label)
                lifting.append(np.asarray(teacher.lifting_legs, bool).copy())
                acted.append(bool(mix.random() < spec.beta))
            if teacher is not None and acted[-1]:
                action = label
            else:
                action = self.act(normalize(obs) if normalize is not None else obs)
            obs, reward, terminated, truncated, info = env.step(action)
            reward = float(reward)
            raw += reward
            total += reward - shift
            steps += 1
            if spec.record:
                observations.append(obs)
                actions.append(np.asarray(action))
                rewards.append(reward)
                terminals.append(bool(terminated))
            if terminated or truncated:
                break

        trajectory = None
        if spec.record:
            trajectory = Trajectory(_stack(observations), np.stack(actions),
                                    np.asarray(rewards, np.float64),
                                    np.asarray(terminals, bool), bool(truncated))
            if teacher is not None:
                trajectory.labels = np.stack(labels)
                trajectory.lifting = np.stack(lifting)
                trajectory.teacher_acted = np.asarray(acted, bool)
        return RolloutResult(spec, total, raw, steps,
                             collector.moments() if collector is not None else None, trajectory,
                             *episode_outcome(info))

    def close(self) -> None:
        self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()
