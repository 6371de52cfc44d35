"""SAC and PI-SAC with the paper's network (paper Sec. IV-D and Appendix A.5).

Networks (all sizes from `VisualPolicyConfig`, so SAC uses the identical phi and head; the
actor, critics and identity phi are in `piars.nets.sac_heads`):
- phi: the paper's `Encoder` (two camera CNNs + linear 128 tanh), with its running observation
  normaliser (paper A.4), shared by the actor and both critics.
- actor: the paper's policy head adapted to a tanh-Gaussian. The head is
  concat(z_t, s^p_t) -> 64 tanh -> 32 tanh -> dim(A) -> tanh; here the last layer has 2 dim(A)
  outputs, the mean u_mu and log-std (clamped to [log_std_min, log_std_max]) of a Gaussian over
  the pre-squash action u, and a = tanh(u) rescaled to the action bounds. The deterministic
  action tanh(u_mu) is therefore exactly the paper's head, and `deterministic_policy` exports it
  as a `VisualPolicy` (the mean rows of the last layer become the head's output layer).
- critics: twin Q(z_t, a) MLPs (``sac.critic_hidden``, ReLU) on the shared z_t. The actor loss
  sees z_t through a stop-gradient, so phi learns from the critic loss only (and, in PI-SAC, from
  the PI loss), following Lee et al. 2020 (PI-SAC).
- target critics: a copy of phi and both Q networks, Polyak-averaged with ``sac.tau``; the
  normaliser statistics are copied, not averaged.
- entropy temperature alpha: learned (``sac.learn_alpha``) towards ``-dim(A)`` by default.

PI-SAC adds the PI losses of `piars.algos.pi.PITrainer` on the same encoder object: one PI step
(its own Adam, ``pi.learning_rate``) every ``sac.pi_every`` SAC gradient steps, on k-step
sub-trajectories of the same replay buffer.

Replay: `piars.runtime.replay.TransitionReplay`, the sub-trajectory buffer (whole episodes,
FIFO, compact depth) plus a terminal flag per stored row, so that SAC can draw single
transitions (every transition of every stored episode, the terminal one included) and PI-SAC
k-step sub-trajectories from the same memory. Observations are stored raw; phi normalises them
with its current statistics at every update.

``sac.encoder="identity"`` replaces phi by the (optionally normalised) flat observation with no
parameters: with ``sac.actor_hidden=[256, 256]`` and ``sac.actor_activation=relu`` the networks
are those of stable-baselines3's default ``MlpPolicy``, which `benchmarks/sac_check.py` uses to
check the algorithm against stable-baselines3 on MuJoCo tasks.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from piars.algos.pi import PIConfig, PITrainer
from piars.errors import ConfigError
from piars.nets.encoder import PROPRIO_KEY, Encoder, ObservationBatch, init_parameters
from piars.nets.head import PolicyHead, rescale_action
from piars.nets.policy import (
    VisualPolicy,
    VisualPolicyConfig,
    build_encoder,
    init_policy_parameters,
)
from piars.nets.sac_heads import GaussianHead, IdentityEncoder, TwinQ, squashed_log_prob
from piars.nets.tensors import as_float_tensor

SAC_ENCODERS = ("paper", "identity")
SAC_ACTIVATIONS = ("tanh", "relu")


@dataclass
class SACConfig:
    """SAC settings (config section ``sac``); defaults follow Haarnoja et al. 2018 and
    stable-baselines3, except the actor's hidden sizes, which are the paper's head."""

    steps_per_iteration: int = 1000    # env steps per logged iteration (whole episodes)
    batch_size: int = 256
    learning_rate: float = 3e-4        # actor, critic (with phi) and temperature
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 100         # uniform random actions for the first env steps
    train_freq: int = 1                # env steps between rounds of gradient steps
    gradient_steps: int = 1            # gradient steps per round
    critic_hidden: list[int] = field(default_factory=lambda: [256, 256])
    actor_hidden: list[int] | None = None   # None: policy.head_hidden (the paper's 64, 32)
    actor_activation: str = "tanh"     # the paper's head uses tanh
    encoder: str = "paper"             # paper: phi; identity: the flat observation
    init_alpha: float = 1.0
    learn_alpha: bool = True
    target_entropy: float | None = None  # None: -dim(A)
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    max_grad_norm: float | None = None
    pi_every: int = 1                  # PI-SAC: one PI step every pi_every SAC steps

    def validate(self) -> None:
        for name in ("steps_per_iteration", "batch_size", "train_freq", "gradient_steps",
                     "pi_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"sac.{name}: must be an integer >= 1, "
                                  f"got {getattr(self, name)}")
        if int(self.learning_starts) < 0:
            raise ConfigError(f"sac.learning_starts: must be >= 0, got {self.learning_starts}")
        if not self.learning_rate > 0:
            raise ConfigError(f"sac.learning_rate: must be > 0, got {self.learning_rate}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ConfigError(f"sac.gamma: must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"sac.tau: must be in (0, 1], got {self.tau}")
        if not self.init_alpha > 0:
            raise ConfigError(f"sac.init_alpha: must be > 0, got {self.init_alpha}")
        if not self.log_std_min < self.log_std_max:
            raise ConfigError(f"sac.log_std_min: must be < sac.log_std_max, got "
                              f"{self.log_std_min} and {self.log_std_max}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ConfigError(f"sac.max_grad_norm: must be > 0 or null, got {self.max_grad_norm}")
        if self.encoder not in SAC_ENCODERS:
            raise ConfigError(f"sac.encoder: {self.encoder!r}; allowed: {', '.join(SAC_ENCODERS)}")
        if self.actor_activation not in SAC_ACTIVATIONS:
            raise ConfigError(f"sac.actor_activation: {self.actor_activation!r}; allowed: "
                              f"{', '.join(SAC_ACTIVATIONS)}")
        for name in ("critic_hidden", "actor_hidden"):
            sizes = getattr(self, name)
            if sizes is None and name == "actor_hidden":
                continue
            if not sizes or any(int(h) < 1 for h in sizes):
                raise ConfigError(f"sac.{name}: a non-empty list of sizes >= 1, got {sizes}")


def _polyak(source: Sequence[torch.Tensor], target: Sequence[torch.Tensor], tau: float) -> None:
    """target <- (1 - tau) target + tau source, in one fused call."""
    if source:
        with torch.no_grad():
            torch._foreach_lerp_(list(target), list(source), tau)


class SACAgent:
    """Networks, optimisers and the update of SAC (``pi_config`` None) or PI-SAC.

    Observations are dicts with the encoder's keys (a flat observation is ``{"proprio": x}``);
    actions inside the agent and the replay are normalised to [-1, 1], `to_env` rescales them.
    """

    def __init__(
        self,
        observation_shapes: Mapping[str, Sequence[int]],
        action_space: gym.spaces.Box,
        config: SACConfig,
        network: VisualPolicyConfig,
        generator: torch.Generator,
        pi_config: PIConfig | None = None,
        pi_generator: torch.Generator | None = None,
    ) -> None:
        config.validate()
        network.validate()
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ConfigError(f"action space: expected a 1-d gymnasium Box, got {action_space}")
        low = np.asarray(action_space.low, np.float32)
        high = np.asarray(action_space.high, np.float32)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ConfigError("action space: SAC needs finite bounds with high > low")
        self.config = config
        self.network = network
        self.action_dim = int(low.size)
        self.action_low, self.action_high = low, high
        self._low_tensor, self._high_tensor = torch.from_numpy(low), torch.from_numpy(high)
        shapes = {key: tuple(int(s) for s in shape) for key, shape in observation_shapes.items()}
        hidden = tuple(config.actor_hidden) if config.actor_hidden is not None \
            else tuple(network.head_hidden)
        with torch.random.fork_rng(devices=[]):  # construction must not draw globally
            if config.encoder == "paper":
                self.encoder: Encoder | IdentityEncoder = build_encoder(network, shapes)
                head_input = network.latent_dim + self.encoder.proprio_dim
            else:
                if set(shapes) != {PROPRIO_KEY} or len(shapes[PROPRIO_KEY]) != 1:
                    raise ConfigError(f"sac.encoder=identity: needs a flat observation, got "
                                      f"keys {sorted(shapes)} (allowed: paper)")
                self.encoder = IdentityEncoder(
                    shapes[PROPRIO_KEY][0], network.normalize_observations,
                    network.clip_observations, network.min_std)
                head_input = self.encoder.latent_dim
            self.actor = GaussianHead(head_input, self.action_dim, hidden,
                                      config.actor_activation, config.log_std_min,
                                      config.log_std_max)
            self.critic = TwinQ(self.encoder.latent_dim, self.action_dim, config.critic_hidden)
        self._init_parameters(generator)
        self.target_encoder = copy.deepcopy(self.encoder)
        self.target_critic = copy.deepcopy(self.critic)
        for p in [*self.target_encoder.parameters(), *self.target_critic.parameters()]:
            p.requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.init_alpha), requires_grad=True)
        self.target_entropy = (-float(self.action_dim) if config.target_entropy is None
                               else float(config.target_entropy))
        lr = config.learning_rate
        # parameter lists built once: the update runs thousands of times on small networks
        self._critic_params = [*self.encoder.parameters(), *self.critic.parameters()]
        self._target_params = [*self.target_encoder.parameters(),
                               *self.target_critic.parameters()]
        self._actor_params = list(self.actor.parameters())
        self._buffers = list(self.encoder.buffers())
        self._target_buffers = list(self.target_encoder.buffers())
        # phi is in the critic's optimiser only: it learns from the critic loss
        self.critic_optimizer = torch.optim.Adam(self._critic_params, lr=lr, foreach=True)
        self.actor_optimizer = torch.optim.Adam(self._actor_params, lr=lr, foreach=True)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=lr)
        self.pi: PITrainer | None = None
        if pi_config is not None:
            if pi_generator is None:
                raise ValueError("PI-SAC needs pi_generator for the auxiliary networks")
            self.pi = PITrainer(self.encoder, self.action_dim, pi_config,  # type: ignore[arg-type]
                                pi_generator)
        self.gradient_steps = 0

    @torch.no_grad()
    def _init_parameters(self, generator: torch.Generator) -> None:
        if isinstance(self.encoder, Encoder):
            # the paper network's scheme for phi (see init_policy_parameters); the probe head
            # is discarded, the actor and critics get PyTorch's default scheme (as SB3)
            with torch.random.fork_rng(devices=[]):
                head = PolicyHead(self.actor.mlp[0].in_features, self.action_low,
                                  self.action_high, hidden=self.actor.hidden)
            init_policy_parameters(VisualPolicy(self.encoder, head), generator,
                                   self.network.init)
        init_parameters(self.actor, generator)
        init_parameters(self.critic, generator)

    # ------------------------------------------------------------ acting

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def head_input(self, obs: ObservationBatch, detach: bool = True) -> torch.Tensor:
        z, proprio = self.encoder.encode(obs)
        features = torch.cat([z, proprio], dim=-1)
        return features.detach() if detach else features

    def sample(self, features: torch.Tensor, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised a = tanh(u) in [-1, 1] and log pi(a), noise from ``generator``."""
        mean, log_std = self.actor(features)
        noise = torch.randn(mean.shape, generator=generator)
        u = mean + noise * log_std.exp()
        return torch.tanh(u), squashed_log_prob(u, mean, log_std)

    @torch.no_grad()
    def act(self, obs: Mapping[str, np.ndarray], generator: torch.Generator | None = None,
            deterministic: bool = False) -> np.ndarray:
        """One unbatched observation -> one normalised action in [-1, 1] (numpy float32)."""
        batch = {key: as_float_tensor(obs[key]).unsqueeze(0)
                 for key in self.encoder.observation_shapes}
        features = self.head_input(batch)
        if deterministic:
            action = torch.tanh(self.actor(features)[0])
        else:
            if generator is None:
                raise ValueError("act: a stochastic action needs a generator")
            action = self.sample(features, generator)[0]
        return action[0].numpy().astype(np.float32)

    def to_env(self, action: np.ndarray) -> np.ndarray:
        """[-1, 1] -> the environment's bounds."""
        squashed = torch.from_numpy(np.asarray(action, np.float32))
        return rescale_action(squashed, self._low_tensor, self._high_tensor).numpy()

    # ------------------------------------------------------------ losses

    def critic_loss(self, batch: Mapping[str, Any], generator: torch.Generator
                    ) -> tuple[torch.Tensor, dict[str, float]]:
        """0.5 * sum over both critics of the mean squared TD error; trains phi and Q."""
        actions = as_float_tensor(batch["actions"])
        rewards = as_float_tensor(batch["rewards"])
        not_done = 1.0 - as_float_tensor(batch["terminal"])
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            next_action, next_logp = self.sample(self.head_input(batch["next_obs"]), generator)
            target_z = self.target_encoder(batch["next_obs"])
            q1_next, q2_next = self.target_critic(target_z, next_action)
            soft_next = torch.min(q1_next, q2_next) - alpha * next_logp
            target = rewards + not_done * self.config.gamma * soft_next
        z = self.encoder(batch["obs"])
        q1, q2 = self.critic(z, actions)
        loss = 0.5 * (F.mse_loss(q1, target) + F.mse_loss(q2, target))
        return loss, {"critic_loss": float(loss.detach()), "q_mean": float(q1.detach().mean()),
                      "target_q_mean": float(target.mean())}

    def actor_loss(self, batch: Mapping[str, Any], generator: torch.Generator
                   ) -> tuple[torch.Tensor, torch.Tensor]:
        """E[alpha log pi(a|s) - min Q(z, a)], a ~ pi; z is detached, so phi gets nothing."""
        features = self.head_input(batch["obs"], detach=True)
        z = features[:, :self.encoder.latent_dim]
        action, logp = self.sample(features, generator)
        q1, q2 = self.critic(z, action)
        loss = (self.log_alpha.detach().exp() * logp - torch.min(q1, q2)).mean()
        return loss, logp

    def alpha_loss(self, logp: torch.Tensor) -> torch.Tensor:
        return -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()

    def _step(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor,
              parameters: Sequence[torch.Tensor]) -> None:
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(parameters, self.config.max_grad_norm)
        optimizer.step()

    def update(self, batch: Mapping[str, Any], generator: torch.Generator,
               pi_batch: Mapping[str, Any] | None = None) -> dict[str, float]:
        """One gradient step: critic (with phi), actor, temperature, targets; then PI."""
        critic_loss, info = self.critic_loss(batch, generator)
        self._step(self.critic_optimizer, critic_loss, self._critic_params)
        actor_loss, logp = self.actor_loss(batch, generator)
        self._step(self.actor_optimizer, actor_loss, self._actor_params)
        # the critics' gradients from the actor loss are dropped (zeroed at their next step)
        self.critic_optimizer.zero_grad(set_to_none=True)
        info["actor_loss"] = float(actor_loss.detach())
        info["entropy"] = float(-logp.detach().mean())
        if self.config.learn_alpha:
            alpha_loss = self.alpha_loss(logp)
            self._step(self.alpha_optimizer, alpha_loss, [self.log_alpha])
            info["alpha_loss"] = float(alpha_loss.detach())
        info["alpha"] = self.alpha
        self.sync_targets(self.config.tau)
        self.gradient_steps += 1
        if self.pi is not None and pi_batch is not None:
            info.update(self.pi.step(pi_batch))
            # PI moved phi; the target encoder follows it at the next Polyak step
        return info

    def sync_targets(self, tau: float) -> None:
        """Polyak-average the target phi and critics; copy the normaliser statistics."""
        _polyak(self._critic_params, self._target_params, tau)
        with torch.no_grad():
            for buffer, target in zip(self._buffers, self._target_buffers, strict=True):
                target.copy_(buffer)  # statistics follow the online encoder exactly

    def wants_pi_step(self) -> bool:
        return self.pi is not None and (self.gradient_steps + 1) % self.config.pi_every == 0

    # ------------------------------------------------------------ export and state

    @torch.no_grad()
    def deterministic_policy(self) -> VisualPolicy:
        """The mean action tanh(u_mu) as the paper's `VisualPolicy` (phi + head), a copy."""
        if not isinstance(self.encoder, Encoder):
            raise ConfigError("sac.encoder=identity has no paper network to export "
                              "(allowed: paper)")
        head = PolicyHead(self.actor.mlp[0].in_features, self.action_low, self.action_high,
                          hidden=self.actor.hidden)
        if self.actor.activation != "tanh":
            raise ConfigError("sac.actor_activation: only the tanh head is the paper's "
                              "(allowed: tanh)")
        source = list(self.actor.mlp)
        for dst, src in zip(head.mlp, source, strict=True):
            if isinstance(dst, nn.Linear):
                dst.weight.copy_(src.weight[:dst.out_features])
                dst.bias.copy_(src.bias[:dst.out_features])
        return VisualPolicy(copy.deepcopy(self.encoder), head)

    def state_dict(self) -> dict[str, Any]:
        state = {
            "encoder": self.encoder.state_dict(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_encoder": self.target_encoder.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "gradient_steps": self.gradient_steps,
        }
        if self.pi is not None:
            state["pi"] = self.pi.state_dict()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.encoder.load_state_dict(state["encoder"])
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_encoder.load_state_dict(state["target_encoder"])
        self.target_critic.load_state_dict(state["target_critic"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        self.gradient_steps = int(state["gradient_steps"])
        if self.pi is not None:
            self.pi.load_state_dict(state["pi"])
