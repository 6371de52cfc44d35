"""The predictive-information (PI) losses and their optimiser (paper Sec. III-B, Appendix A).

For a sub-trajectory tau = (s_t, a_t..a_{t+k-1}, r_t..r_{t+k-1}, s_{t+k}):

- InfoNCE on the future observation, negatives are the other futures in the batch:
  L_nce(b) = -[f_bb - log (1/B) sum_c exp f_bc], f_bc = dot(z^past_b, z^future_c), where only
  z^past has unit length (``critic="dot"``, the paper's Appendix A.2). This equals the
  cross-entropy of the row-softmax against the diagonal minus log B, so it lies in
  [-log B, inf) and -L_nce is a lower bound of the mutual information I(z_t; s^v_{t+k}).
  ``critic="cosine"`` (an option) also normalises z^future and divides by ``temperature``; its
  logits then lie in [-1/T, 1/T] and L_nce(b) >= log(1 + (B-1) e^{-2/T}) - log B
  (`cosine_infonce_floor`), about -1.9 nats at B = 64 and T = 1.
- Reward: L_r(b) = sum_{j<k} (r_hat_{t+j} - r_{t+j})^2, r_hat from the recurrent model g.
  By default the targets are normalised, r <- (r - mean) / std with running moments of every
  sampled reward (``reward_normalization="running"``); the paper uses raw rewards, but ours
  (forward progress per 50 ms step, at most ~0.02) would make this term ~1e-4 of InfoNCE and
  teach phi nothing about rewards (docs/NETWORKS.md, representation check).

Reduction over the batch: the total loss is summed over the batch (``reduction="sum"``, the
default, as the paper writes it); ``"mean"`` divides by B. With Adam the two give the same
updates apart from Adam's epsilon (Adam divides the gradient by its running RMS, so a constant
factor B cancels), and both losses are scaled alike, so their balance does not change either.
The logged values are per-sample means whatever the reduction, so runs with different batch
sizes compare.

Gradients: the past and reward branches train phi (CNNs and projection); the future branch
sees phi_v(s^v_{t+k}) through a stop-gradient, so only h learns from it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from piars.errors import CheckpointError, ConfigError
from piars.moments import Moments
from piars.nets.encoder import Encoder, init_parameters
from piars.nets.pi_heads import CRITICS as PI_CRITICS
from piars.nets.pi_heads import PIAuxiliary
from piars.nets.tensors import as_float_tensor

# The PI horizon k per task (paper Appendix A.1): 30 on indoor navigation, whose task needs a
# longer planning horizon, 5 on every other task.
INDOOR_NAVIGATION_PI_K = 30
DEFAULT_PI_K = 5


def default_pi_k(env_id: str) -> int:
    """k = 30 on indoor navigation (whatever the engine or version), 5 on every other task."""
    task = env_id.rpartition("/")[2]
    return INDOOR_NAVIGATION_PI_K if task.startswith("IndoorNavigation") else DEFAULT_PI_K


REDUCTIONS = ("sum", "mean")
REWARD_NORMALIZATIONS = ("running", "none")
# How pi.max_grad_norm clips: "global", the norm of all gradients together; "per_tensor", each
# parameter tensor's gradient on its own (as the authors' released code does).
GRAD_CLIPS = ("global", "per_tensor")


@dataclass
class PIConfig:
    """PI settings (section ``pi``); defaults are the paper's.

    ``k``: the default here is 5; a run config that does not set ``pi.k`` gets the task's k
    from `default_pi_k` when it loads (30 for indoor navigation).
    """

    k: int = 5
    batch_size: int = 512
    learning_rate: float = 1e-4
    steps_per_iteration: int = 2
    # "dot": f = dot(z^past, z^future), only z^past normalised (the paper's). "cosine": both
    # normalised and divided by ``temperature`` (logits capped at +-1/temperature).
    critic: str = "dot"
    temperature: float = 1.0
    reward_weight: float = 1.0
    reduction: str = "sum"
    max_grad_norm: float | None = None
    grad_clip: str = "global"
    # An L2 penalty weight_decay * sum(p^2) / 2 over the encoder and the auxiliary networks,
    # added to the loss before the gradients are clipped (not AdamW's decoupled decay).
    weight_decay: float = 0.0
    # "running": the reward loss sees (r - mean) / std with the running moments of every reward
    # sampled so far, so its weight against InfoNCE does not depend on the task's reward units
    # (per-step progress rewards of ~0.01 m otherwise make it vanish). "none": raw rewards.
    reward_normalization: str = "running"

    @staticmethod
    def task_defaults(env_id: str) -> dict[str, Any]:
        """What the config loader sets from the task when a config leaves it unset (or null)."""
        return {"k": default_pi_k(env_id)}

    def validate(self) -> None:
        if int(self.k) < 1:
            raise ConfigError(f"pi.k: must be an integer >= 1, got {self.k}")
        if int(self.batch_size) < 2:
            raise ConfigError(f"pi.batch_size: InfoNCE needs in-batch negatives, so >= 2, "
                              f"got {self.batch_size}")
        if not self.learning_rate > 0:
            raise ConfigError(f"pi.learning_rate: must be > 0, got {self.learning_rate}")
        if int(self.steps_per_iteration) < 0:
            raise ConfigError(f"pi.steps_per_iteration: must be >= 0, "
                              f"got {self.steps_per_iteration}")
        if self.critic not in PI_CRITICS:
            raise ConfigError(f"pi.critic: {self.critic!r}; allowed: {', '.join(PI_CRITICS)}")
        if not self.temperature > 0:
            raise ConfigError(f"pi.temperature: must be > 0, got {self.temperature}")
        if self.critic == "dot" and self.temperature != 1.0:
            raise ConfigError(f"pi.temperature: only pi.critic=cosine uses a temperature "
                              f"(the dot critic learns its scale); got {self.temperature} "
                              f"with pi.critic=dot")
        if not self.reward_weight >= 0:
            raise ConfigError(f"pi.reward_weight: must be >= 0, got {self.reward_weight}")
        if self.reduction not in REDUCTIONS:
            raise ConfigError(f"pi.reduction: {self.reduction!r}; allowed: {', '.join(REDUCTIONS)}")
        if self.reward_normalization not in REWARD_NORMALIZATIONS:
            raise ConfigError(f"pi.reward_normalization: {self.reward_normalization!r}; "
                              f"allowed: {', '.join(REWARD_NORMALIZATIONS)}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ConfigError(f"pi.max_grad_norm: must be > 0 or null, got {self.max_grad_norm}")
        if self.grad_clip not in GRAD_CLIPS:
            raise ConfigError(f"pi.grad_clip: {self.grad_clip!r}; allowed: {', '.join(GRAD_CLIPS)}")
        if not self.weight_decay >= 0:
            raise ConfigError(f"pi.weight_decay: must be >= 0, got {self.weight_decay}")


# Below this the reward std is taken as 1 (a batch of equal rewards would divide by 0).
MIN_REWARD_STD = 1e-6


def infonce_per_sample(logits: torch.Tensor) -> torch.Tensor:
    """(B, B) logits with positives on the diagonal -> the InfoNCE loss of each row, (B,)."""
    batch = logits.shape[0]
    if logits.shape != (batch, batch) or batch < 2:
        raise ValueError(f"InfoNCE needs square logits with B >= 2, got {tuple(logits.shape)}")
    log_mean_exp = torch.logsumexp(logits, dim=1) - math.log(batch)
    return -(logits.diagonal() - log_mean_exp)


def cosine_infonce_floor(batch_size: int, temperature: float = 1.0) -> float:
    """The least per-sample InfoNCE loss the cosine critic can reach at batch size B.

    With |f| <= 1/T the loss of a row is smallest when its positive logit is 1/T and every
    negative -1/T: L >= -1/T + log(e^{1/T} + (B-1) e^{-1/T}) - log B.
    """
    return math.log1p((batch_size - 1) * math.exp(-2.0 / temperature)) - math.log(batch_size)


def reward_per_sample(predicted: torch.Tensor, rewards: torch.Tensor) -> torch.Tensor:
    """Sum over the k steps of the squared reward error, (B, k) -> (B,)."""
    return ((predicted - rewards) ** 2).sum(dim=1)


class RewardMoments:
    """The running scale of the rewards the PI reward loss sees (`piars.moments.Moments`)."""

    def __init__(self) -> None:
        self.moments = Moments.empty(())

    def update(self, rewards: np.ndarray) -> None:
        self.moments.update(np.asarray(rewards, np.float64).reshape(-1))

    @property
    def count(self) -> int:
        return self.moments.count

    @property
    def mean(self) -> float:
        return float(self.moments.mean)

    @property
    def std(self) -> float:
        std = math.sqrt(float(self.moments.variance()))
        return std if std > MIN_REWARD_STD else 1.0

    def normalize(self, rewards: torch.Tensor) -> torch.Tensor:
        return (rewards - self.mean) / self.std

    def state_dict(self) -> dict[str, float]:
        return {"count": self.count, "mean": self.mean, "m2": float(self.moments.m2)}

    def load_state_dict(self, state: Mapping[str, float]) -> None:
        self.moments = Moments.from_state((state["count"], state["mean"], state["m2"]))


class PITrainer:
    """PI gradient steps on phi and the auxiliary networks, with one Adam optimiser.

    ``encoder`` is shared with the policy (the same module object): a step changes the policy's
    phi in place. The policy head is not touched. A batch is a mapping with
    ``obs`` ({key: (B, ...)} at t), ``actions`` (B, k, A), ``rewards`` (B, k) and ``next_obs``
    ({key: (B, ...)} at t + k), as ``ReplayBuffer.sample`` returns it.
    """

    def __init__(
        self,
        encoder: Encoder,
        action_dim: int,
        config: PIConfig,
        generator: torch.Generator,
    ) -> None:
        config.validate()
        self.config = config
        self.encoder = encoder
        self.action_dim = int(action_dim)
        with torch.random.fork_rng(devices=[]):
            self.aux = PIAuxiliary(encoder.latent_dim, encoder.future_dim, self.action_dim,
                                   critic=config.critic, temperature=config.temperature)
        init_parameters(self.aux, generator)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=config.learning_rate)
        self.reward_moments = RewardMoments()
        self.num_steps = 0

    def parameters(self) -> list[torch.nn.Parameter]:
        return list(self.encoder.parameters()) + list(self.aux.parameters())

    def losses(self, batch: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """Per-sample losses (B,) and the logits, with the autograd graph attached."""
        actions = as_float_tensor(batch["actions"])
        rewards = as_float_tensor(batch["rewards"])
        if actions.dim() != 3 or actions.shape[-1] != self.action_dim:
            raise ValueError(f"batch actions: expected (B, k, {self.action_dim}), "
                             f"got {tuple(actions.shape)}")
        if rewards.shape != actions.shape[:2]:
            raise ValueError(f"batch rewards: expected {tuple(actions.shape[:2])}, "
                             f"got {tuple(rewards.shape)}")
        if self.config.reward_normalization == "running":
            rewards = self.reward_moments.normalize(rewards)
        z = self.encoder(batch["obs"])
        z_past = self.aux.past(z)
        z_future = self.aux.future(self.encoder.future_features(batch["next_obs"]))
        logits = self.aux.logits(z_past, z_future)
        predicted = self.aux.reward_model.rollout(z, actions)
        return {
            "infonce": infonce_per_sample(logits),
            "reward": reward_per_sample(predicted, rewards),
            "logits": logits,
        }

    def total_loss(self, terms: Mapping[str, torch.Tensor]) -> torch.Tensor:
        per_sample = terms["infonce"] + self.config.reward_weight * terms["reward"]
        loss = per_sample.sum() if self.config.reduction == "sum" else per_sample.mean()
        if self.config.weight_decay > 0:
            squares = torch.stack([p.pow(2).sum() for p in self.parameters()]).sum()
            loss = loss + 0.5 * self.config.weight_decay * squares
        return loss

    def _clip_gradients(self) -> float:
        """Clip by pi.max_grad_norm; returns the norm of all gradients before clipping."""
        parameters = [p for p in self.parameters() if p.grad is not None]
        if self.config.grad_clip == "global":
            return float(torch.nn.utils.clip_grad_norm_(parameters, self.config.max_grad_norm))
        total = torch.linalg.vector_norm(
            torch.stack([torch.linalg.vector_norm(p.grad) for p in parameters]))
        for p in parameters:
            torch.nn.utils.clip_grad_norm_([p], self.config.max_grad_norm)
        return float(total)

    def step(self, batch: Mapping[str, Any]) -> dict[str, float]:
        """One Adam step; returns per-sample mean losses and the InfoNCE top-1 accuracy."""
        self.encoder.train()
        self.aux.train()
        if self.config.reward_normalization == "running":
            self.reward_moments.update(np.asarray(batch["rewards"]))
        terms = self.losses(batch)
        loss = self.total_loss(terms)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = float("nan")
        if self.config.max_grad_norm is not None:
            grad_norm = self._clip_gradients()
        self.optimizer.step()
        self.num_steps += 1
        with torch.no_grad():
            logits = terms["logits"]
            accuracy = (logits.argmax(dim=1) == torch.arange(logits.shape[0])).float().mean()
            out = {
                "pi/infonce": float(terms["infonce"].mean()),
                "pi/reward": float(terms["reward"].mean()),
                "pi/total": float(terms["infonce"].mean()
                                  + self.config.reward_weight * terms["reward"].mean()),
                "pi/accuracy": float(accuracy),
            }
        if self.config.max_grad_norm is not None:
            out["pi/grad_norm"] = grad_norm
        return out

    @torch.no_grad()
    def evaluate(self, batch: Mapping[str, Any]) -> dict[str, float]:
        """The same per-sample means as ``step`` without changing anything."""
        terms = self.losses(batch)
        return {"pi/infonce": float(terms["infonce"].mean()),
                "pi/reward": float(terms["reward"].mean())}

    def state_dict(self) -> dict[str, Any]:
        """Encoder (shared with the policy), auxiliary nets, optimiser and step count."""
        return {
            "encoder": self.encoder.state_dict(),
            "aux": self.aux.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "reward_moments": self.reward_moments.state_dict(),
            "num_steps": self.num_steps,
            "critic": self.config.critic,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        # The two critics have the same parameters, so a state of the other kind would load and
        # silently mean something else. States from before the option were all cosine.
        saved_critic = state.get("critic", "cosine")
        if saved_critic != self.config.critic:
            raise CheckpointError(f"pi.critic: the checkpoint was trained with "
                                  f"critic {saved_critic!r}, this run uses "
                                  f"{self.config.critic!r}; set pi.critic={saved_critic} "
                                  f"to resume it")
        self.encoder.load_state_dict(state["encoder"])
        self.aux.load_state_dict(state["aux"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.reward_moments.load_state_dict(state["reward_moments"])
        self.num_steps = int(state["num_steps"])
