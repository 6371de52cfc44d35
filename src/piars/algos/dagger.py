"""DAgger (Ross et al. 2011): a depth student distilled from a privileged teacher.

The teacher is a scripted planner that reads ground truth (``dagger.teacher``: the stone-course
oracle, `piars.envs.oracle`); it runs inside the rollout workers, which hold the environment.
The student is the paper's network (`piars.nets.policy.VisualPolicy`: the same encoder, head
and observations as PI-ARS), optionally with a binned head (``policy.kwargs.action_bins``) so
that the foothold offsets are learned as a choice over values, not as an average of them.

One iteration is one DAgger round:
1. `DAgger.collect`: ``dagger.episodes_per_round`` rollouts on the backend, each step executed
   by the teacher with probability beta (the round's, ``beta_first * beta_decay**(round - 1)``,
   at least ``beta_min``) and by the student otherwise; the teacher labels every step;
2. `DAgger.update`: the rollouts' observation statistics join the normaliser (merged in
   rollout order, as ARS V2 does), the labelled episodes join one aggregated dataset of at most
   ``dagger.capacity_steps`` observations (oldest episodes out first), and the student takes
   ``dagger.epochs`` shuffled passes over the whole dataset (or ``dagger.gradient_steps``
   steps, as many passes as that takes: a student whose rollouts end early adds little data,
   and still needs the steps).
The loss per step: squared error on the regressed dimensions (squashed to [-1, 1]) and
cross-entropy against two-hot targets on the binned ones, each dimension of a leg's foothold
and swing height weighted ``dagger.liftoff_weight`` on the steps where that leg lifts off,
the only steps whose command the controller reads for it (docs/ENV_API.md).

The network is built without its internal normaliser and the engine's normaliser sits in front
of it, as in PI-ARS; the checkpoint holds both under the keys a searched network's do
(``policy``, ``normalizer``), so ``init_from`` takes a student into piars or ars_e2e. Every
random draw comes from a stream derived from the run seed: the courses of round i from
(seed, STREAM_DAGGER_ENV, i, k), the teacher/student mixing from (seed, STREAM_DAGGER_MIX, i,
k), the batch order from (seed, STREAM_DAGGER_SHUFFLE, i); a resumed run repeats exactly what
an uninterrupted one does, on any backend.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from piars.algos.ars_algorithm import env_spaces, search_network_config
from piars.algos.interface import Counters, EvalEpisode, IterationResult
from piars.algos.search import check_same_network
from piars.config import Config
from piars.errors import ConfigError
from piars.nets.encoder import as_observation_dict, upgrade_network_state
from piars.nets.head import PolicyHead, decode_bins, two_hot
from piars.nets.policy import VisualPolicy, make_visual_policy
from piars.normalization import NORMALIZER_CLIP, ObservationNormalizer
from piars.runtime.backends import Backend, make_backend
from piars.runtime.noise import STREAM_INIT, derive_seed, stream_rng, torch_generator
from piars.runtime.policies import FlatParameters, load_policy_state, policy_state
from piars.runtime.replay import DEPTH_FORMATS, LabelledReplay
from piars.runtime.rollout import (
    TEACHERS,
    Broadcast,
    RolloutResult,
    RolloutSpec,
    WorkerSpec,
    success_rate,
)

# Seed streams of this module (the engine uses 0-5, PI-ARS 101-102, SAC 111-115).
STREAM_DAGGER_ENV = 121
STREAM_DAGGER_MIX = 122
STREAM_DAGGER_SHUFFLE = 123

# Per leg (FR, FL, RR, RL): the command entries it reads at lift-off (foothold x, y, z and
# swing height, docs/ENV_API.md).
LEG_ACTIONS = tuple((3 * leg, 3 * leg + 1, 3 * leg + 2, 12 + leg) for leg in range(4))
# Foothold x entries and their range in metres (-0.05 .. 0.1 m at -1 .. 1).
FOOTHOLD_X_ACTIONS = (0, 3, 6, 9)
FOOTHOLD_X_RANGE_M = 0.15

_BROADCAST_KEYS = itertools.count(1)


@dataclass
class DAggerConfig:
    """The ``dagger`` section: the teacher, the rounds and the supervised steps."""

    teacher: str = "oracle"             # a name in piars.runtime.rollout.TEACHERS
    teacher_safety_margin_m: float | None = None  # how far inside an edge the teacher's toe
                                        # lands; None: its default (OracleParams, 5 mm)
    episodes_per_round: int = 16        # rollouts per round (iteration)
    beta_first: float = 1.0             # the first round's probability that the teacher acts
    beta_decay: float = 0.5             # beta of round i: beta_first * beta_decay ** (i - 1)
    beta_min: float = 0.0               # ... but never below this
    capacity_steps: int = 200_000       # the aggregated dataset's bound, in observations
    depth_format: str = "uint16_mm"     # how the dataset stores depth (replay.depth_format)
    epochs: int = 2                     # passes over the dataset per round ...
    gradient_steps: int | None = None   # ... or, when set, exactly this many steps per round
                                        # (in shuffled passes, the last one cut short)
    batch_size: int = 256
    learning_rate: float = 3e-4         # Adam
    max_grad_norm: float | None = 10.0  # clip the global gradient norm; None: no clipping
    liftoff_weight: float = 10.0        # weight of a leg's entries on its lift-off steps
    stride_change_weight: float = 0.0   # ... times 1 + this per cm that the teacher's lift-off
                                        # foothold x departs from its standing legs' stride
    obs_clip: float | None = NORMALIZER_CLIP  # clip normalised observations; None: no clip

    def validate(self) -> None:
        if self.teacher not in TEACHERS:
            raise ConfigError(f"dagger.teacher={self.teacher!r} is unknown (allowed: "
                              f"{', '.join(TEACHERS)})")
        margin = self.teacher_safety_margin_m
        if margin is not None and not (math.isfinite(margin) and 0.0 <= margin <= 0.05):
            raise ConfigError(f"dagger.teacher_safety_margin_m={margin} must be in [0, 0.05] m "
                              "or null (the teacher's default)")
        for name in ("episodes_per_round", "epochs", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"dagger.{name}={value!r} must be an integer >= 1")
        if not isinstance(self.capacity_steps, int) or self.capacity_steps < 2:
            raise ConfigError(f"dagger.capacity_steps={self.capacity_steps!r} must be an "
                              "integer >= 2")
        if self.gradient_steps is not None and self.gradient_steps < 1:
            raise ConfigError(f"dagger.gradient_steps={self.gradient_steps} must be "
                              ">= 1 or null (dagger.epochs decides)")
        for name in ("beta_first", "beta_decay", "beta_min"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"dagger.{name}={value} must be in [0, 1]")
        if self.beta_min > self.beta_first:
            raise ConfigError(f"dagger.beta_min={self.beta_min} must be at most "
                              f"dagger.beta_first={self.beta_first}")
        if self.depth_format not in DEPTH_FORMATS:
            raise ConfigError(f"dagger.depth_format={self.depth_format!r} is unknown (allowed: "
                              f"{', '.join(DEPTH_FORMATS)})")
        for name in ("learning_rate", "liftoff_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"dagger.{name}={value} must be a positive number")
        if not (math.isfinite(self.stride_change_weight) and self.stride_change_weight >= 0):
            raise ConfigError(f"dagger.stride_change_weight={self.stride_change_weight} must "
                              "be a number >= 0")
        for name in ("max_grad_norm", "obs_clip"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ConfigError(f"dagger.{name}={value} must be a positive number or null")

    def beta(self, round_: int) -> float:
        """The probability that the teacher acts in round ``round_`` (1 for the first)."""
        return max(self.beta_min, self.beta_first * self.beta_decay ** (round_ - 1))


def stride_departures_cm(labels: torch.Tensor, lifting: torch.Tensor) -> torch.Tensor:
    """(B, action_dim) labels and (B, 4) lift-off flags -> (B, 4): how far each leg's labelled
    foothold x lies past (+) or short of (-) the stride, the mean labelled x of the legs not
    lifting off at that step, in cm; 0 at a step where every leg lifts off."""
    x = labels[:, list(FOOTHOLD_X_ACTIONS)]  # normalised: 2 units span the x range
    standing = (~lifting).float()
    count = standing.sum(dim=1, keepdim=True)
    stride = (x * standing).sum(dim=1, keepdim=True) / count.clamp(min=1.0)
    departure_cm = (x - stride) * (0.5 * FOOTHOLD_X_RANGE_M * 100.0)
    return torch.where(count > 0, departure_cm, torch.zeros_like(departure_cm))


def step_weights(lifting: torch.Tensor, action_dim: int, liftoff_weight: float,
                 labels: torch.Tensor | None = None, stride_change_weight: float = 0.0
                 ) -> torch.Tensor:
    """(B, 4) lift-off flags -> (B, action_dim) loss weights: ``liftoff_weight`` on a leg's
    foothold and swing-height entries at the steps it lifts off, 1 elsewhere.

    With ``stride_change_weight`` > 0 and the (B, action_dim) ``labels``, a lifting leg's
    weight is further multiplied by 1 + stride_change_weight * d, d the centimetres between
    its labelled foothold x and the stride (`stride_departures_cm`). The oracle labels the
    standing legs with the stride the velocity asks for, and departs from it only where the
    terrain forces a longer or shorter step: those few lift-offs decide a crossing, and a
    squared error over all steps alike fits them least (docs/DAGGER.md)."""
    weights = torch.ones(lifting.shape[0], action_dim)
    lift_weight = torch.full(lifting.shape, float(liftoff_weight))
    if stride_change_weight > 0.0 and labels is not None:
        change_cm = stride_departures_cm(labels, lifting).abs()
        lift_weight = lift_weight * (1.0 + stride_change_weight * change_cm)
    for leg, entries in enumerate(LEG_ACTIONS):
        for entry in entries:
            if entry < action_dim:
                weights[:, entry] = torch.where(lifting[:, leg], lift_weight[:, leg], 1.0)
    return weights


def imitation_loss(head: PolicyHead, features: torch.Tensor, labels: torch.Tensor,
                   weights: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The weighted loss of ``head`` on (features, labels): squared error on the regressed
    entries, cross-entropy against two-hot targets on the binned ones, each summed over the
    entries and averaged over the batch. Returns (loss, parts and the decoded actions)."""
    regressed, logits = head.outputs(features)
    target = head.squash(labels).clamp(-1.0, 1.0)
    reg = list(head.regressed)
    squared = ((regressed - target[:, reg]) ** 2 * weights[:, reg]).sum(dim=1).mean()
    squashed = torch.empty_like(target)
    squashed[:, reg] = regressed.detach()
    cross = torch.zeros(())
    if head.bins:
        binned = list(head.binned)
        log_p = torch.log_softmax(logits, dim=-1)
        targets = two_hot(target[:, binned], head.bins)
        cross = (-(targets * log_p).sum(dim=-1) * weights[:, binned]).sum(dim=1).mean()
        squashed[:, binned] = decode_bins(logits.detach(), head.centres, head.bin_window)
    return squared + cross, {"squared": squared.detach(), "cross_entropy": cross.detach(),
                             "squashed": squashed, "target": target}


class DAgger:
    """Rounds of teacher-labelled student rollouts and supervised passes over their union."""

    name = "dagger"
    label = "dagger"
    curve_labels = ("student rollouts, beta-mixed (mean +- std)", "student alone (evaluation)")

    def __init__(self, config: Config, backend: Backend | None = None) -> None:
        self.config = config
        self.dagger_config: DAggerConfig = config.dagger
        d = self.dagger_config
        network = search_network_config(config)
        observation_space, action_space = env_spaces(config)
        self.policy: VisualPolicy = make_visual_policy(
            observation_space, action_space, torch_generator(config.seed, STREAM_INIT),
            config=network)
        self.action_dim = int(np.prod(action_space.shape))
        self.normalizer = ObservationNormalizer(d.obs_clip)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=d.learning_rate)
        encoder = self.policy.encoder
        self.dataset = LabelledReplay(d.capacity_steps, encoder.observation_shapes,
                                      self.action_dim, depth_keys=encoder.camera_keys,
                                      depth_format=d.depth_format)
        self.gradient_steps = 0
        # The worker's network is the same; its searched "theta" is the head, written from
        # the broadcast (the ARS worker's path, with no perturbation: sign 0).
        self.flat = FlatParameters(self.policy, ["head."])
        c = config
        self.worker_spec = WorkerSpec(
            c.env.id, dict(c.env.kwargs), c.env.max_episode_steps, "visual",
            {"config": network}, ("head.",), self.flat.size,
            derive_seed(c.seed, STREAM_DAGGER_ENV), c.seed, c.eval.max_episode_steps,
            teacher=d.teacher, teacher_safety_margin_m=d.teacher_safety_margin_m)
        self._owns_backend = backend is None
        self.backend = backend

    def episodes_per_iteration(self) -> int:
        return self.dagger_config.episodes_per_round

    # ------------------------------------------------------------ rollouts

    def broadcast(self) -> Broadcast:
        return Broadcast(key=next(_BROADCAST_KEYS), policy_state=policy_state(self.policy),
                         theta=self.flat.get(), noise_std=0.0,
                         normalizer=self.normalizer.snapshot())

    def run(self, specs: Sequence[RolloutSpec]) -> list[RolloutResult]:
        if self.backend is None:
            b = self.config.backend
            self.backend = make_backend(b.name, self.worker_spec, b.workers, b.ray_address)
        return self.backend.run(self.broadcast(), specs)

    def round_specs(self, round_: int) -> list[RolloutSpec]:
        """The rollouts of round ``round_``: their courses and mixing draws."""
        seed = self.config.seed
        beta = self.dagger_config.beta(round_)
        return [RolloutSpec(k, 0, -1, derive_seed(seed, STREAM_DAGGER_ENV, round_, k),
                            train=True, record=True, beta=beta,
                            mix_seed=derive_seed(seed, STREAM_DAGGER_MIX, round_, k))
                for k in range(self.dagger_config.episodes_per_round)]

    def collect(self, counters: Counters) -> list[RolloutResult]:
        """1. The round's beta-mixed rollouts, labelled by the teacher in the workers."""
        return self.run(self.round_specs(counters.iteration))

    # ------------------------------------------------------------ learning

    def update(self, counters: Counters, collected: list[RolloutResult]) -> IterationResult:
        results = collected
        # 2. the normaliser merge (the batches below and the next rollouts use it), the
        # dataset, the supervised passes
        self.normalizer.merge(r.obs_moments for r in results if r.obs_moments is not None)
        keys = self.policy.encoder.observation_shapes
        acted = []
        for result in results:
            t = result.trajectory
            if t is None or t.labels is None or t.lifting is None:
                raise RuntimeError("a DAgger rollout came back without its labels")
            self.dataset.add_labelled_episode(as_observation_dict(t.observations, keys),
                                              t.labels, t.lifting, t.rewards)
            acted.append(t.teacher_acted)
        t0 = time.perf_counter()
        metrics = self.train_round(counters.iteration)
        train_s = time.perf_counter() - t0
        raw = np.array([r.raw_return for r in results])
        distances = [r.distance_m for r in results if r.distance_m is not None]
        metrics.update({
            "return_mean": float(raw.mean()), "return_max": float(raw.max()),
            "return_std": float(raw.std()),
            "train_success_rate": success_rate([r.success for r in results]),
            "train_distance_mean_m": float(np.mean(distances)) if distances else math.nan,
            "beta": self.dagger_config.beta(counters.iteration),
            "teacher_share": float(np.concatenate(acted).mean()),
            "dataset_steps": float(self.dataset.num_labels),
            "dataset_episodes": float(self.dataset.num_episodes),
            "gradient_steps_total": float(self.gradient_steps),
        })
        return IterationResult(len(results), sum(r.steps for r in results), metrics,
                               {"train_s": train_s})

    def _prepared(self, obs: Mapping[str, np.ndarray]) -> dict[str, torch.Tensor]:
        """What the workers feed the network: the engine's frozen normalisation."""
        normalized = self.normalizer.snapshot()(dict(obs))
        return self.policy.encoder.prepare({k: np.asarray(v, np.float32)
                                            for k, v in normalized.items()})

    def train_round(self, round_: int) -> dict[str, float]:
        """``dagger.epochs`` shuffled passes over the dataset (or ``dagger.gradient_steps``
        steps); the round's mean losses."""
        d = self.dagger_config
        rows = self.dataset.labelled_rows()
        rng = stream_rng(self.config.seed, STREAM_DAGGER_SHUFFLE, round_)
        totals: dict[str, float] = {}
        steps = 0
        x_error_m, x_count = 0.0, 0
        head = self.policy.head
        self.policy.train()
        done = False
        passes = d.epochs if d.gradient_steps is None else math.ceil(
            d.gradient_steps / math.ceil(rows.size / d.batch_size))
        for _ in range(passes):
            order = rows[rng.permutation(rows.size)]
            for start in range(0, order.size, d.batch_size):
                batch = self.dataset.batch(order[start:start + d.batch_size])
                prepared = self._prepared(batch["obs"])
                labels = torch.from_numpy(batch["labels"])
                lifting = torch.from_numpy(batch["lifting"])
                weights = step_weights(lifting, self.action_dim, d.liftoff_weight, labels,
                                       d.stride_change_weight)
                z = self.policy.encoder.encode_prepared(prepared)
                features = torch.cat([z, prepared["proprio"]], dim=-1)
                loss, parts = imitation_loss(head, features, labels, weights)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if d.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(self.policy.parameters(), d.max_grad_norm)
                self.optimizer.step()
                self.gradient_steps += 1
                steps += 1
                for key, value in (("loss", loss.detach()), ("loss_squared", parts["squared"]),
                                   ("loss_cross_entropy", parts["cross_entropy"])):
                    totals[key] = totals.get(key, 0.0) + float(value)
                # the foothold x the controller reads: how far the student's is from the
                # teacher's at the lift-off steps, in metres
                for leg, entry in enumerate(FOOTHOLD_X_ACTIONS):
                    mask = lifting[:, leg]
                    if mask.any():
                        gap = (parts["squashed"][mask, entry] - parts["target"][mask, entry])
                        x_error_m += float(gap.abs().sum()) * 0.5 * FOOTHOLD_X_RANGE_M
                        x_count += int(mask.sum())
                if d.gradient_steps is not None and steps >= d.gradient_steps:
                    done = True
                    break
            if done:
                break
        self.policy.eval()
        out = {f"dagger/{key}": value / max(steps, 1) for key, value in totals.items()}
        out["dagger/liftoff_x_error_m"] = x_error_m / x_count if x_count else math.nan
        out["gradient_steps"] = float(steps)
        return out

    # ------------------------------------------------------------ evaluation and state

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        """The student alone (no teacher), one episode per seed."""
        specs = [RolloutSpec(k, 0, -1, seed, train=False) for k, seed in enumerate(env_seeds)]
        return [EvalEpisode(r.spec.env_seed, r.raw_return, r.steps, r.success, r.distance_m)
                for r in self.run(specs)]

    def state_dict(self) -> dict[str, Any]:
        return {"policy": policy_state(self.policy), "normalizer": self.normalizer.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "gradient_steps": self.gradient_steps, "replay": self.dataset.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_policy_state(self.policy, state["policy"])
        self.normalizer.load_state_dict(state["normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.gradient_steps = int(state["gradient_steps"])
        self.dataset.load_state_dict(state["replay"])

    def start_from(self, network: dict[str, Any]) -> None:
        """Another run's network (and normaliser) as the student's start; the dataset and the
        optimiser start afresh."""
        theirs = upgrade_network_state(self.policy, network["policy"])  # of an earlier piars
        check_same_network(policy_state(self.policy), theirs)
        load_policy_state(self.policy, theirs)
        if network.get("normalizer") is not None:
            self.normalizer.load_state_dict(network["normalizer"])

    def close(self) -> None:
        if self.backend is not None and self._owns_backend:
            self.backend.close()
            self.backend = None


def make_dagger(config: Config, backend: Backend | None = None) -> DAgger:
    return DAgger(config, backend)
