"""The policy head theta of PI-ARS (paper Appendix A.3): the part ARS searches.

concat(z_t, s^p_t) -> 64 tanh -> 32 tanh -> dim(A), then tanh-squashed to [-1, 1] and rescaled
to the action bounds. Our environments take normalised actions, so their bounds are [-1, 1] and
the rescale is the identity, but any per-dimension bounds work.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from piars.errors import ConfigError


def rescale_action(squashed: torch.Tensor, low: torch.Tensor,
                   high: torch.Tensor) -> torch.Tensor:
    """A tanh output in [-1, 1] -> the action bounds [low, high], per dimension: the one
    rescale of the head, of its exported TorchScript copy and of SAC's actions (tensors only,
    so that TorchScript compiles it)."""
    return low + (squashed + 1.0) * 0.5 * (high - low)


class PolicyHead(nn.Module):
    def __init__(
        self,
        input_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        hidden: Sequence[int] = (64, 32),
    ) -> None:
        super().__init__()
        low = np.asarray(action_low, dtype=np.float32).reshape(-1)
        high = np.asarray(action_high, dtype=np.float32).reshape(-1)
        if low.shape != high.shape or low.size == 0:
            raise ConfigError(f"action bounds: low {low.shape} and high {high.shape} must be "
                              "non-empty and of the same shape")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ConfigError("action bounds: need finite bounds with high > low in every "
                              "dimension")
        if input_dim < 1 or any(int(h) < 1 for h in hidden):
            raise ConfigError(f"policy.head_hidden: sizes must be >= 1, got {tuple(hidden)}")
        self.input_dim = int(input_dim)
        self.action_dim = int(low.size)
        layers: list[nn.Module] = []
        width = self.input_dim
        for h in hidden:
            layers += [nn.Linear(width, int(h)), nn.Tanh()]
            width = int(h)
        layers.append(nn.Linear(width, self.action_dim))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("action_low", torch.as_tensor(low))
        self.register_buffer("action_high", torch.as_tensor(high))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mlp(features))  # in [-1, 1]
        return rescale_action(squashed, self.action_low, self.action_high)


def make_head_policy(observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                     generator: torch.Generator, hidden: Sequence[int] = (64, 32)) -> PolicyHead:
    """``policy.name=head``: the head alone on a flat observation (no encoder), initialised as
    the paper's network's head is (`piars.nets.policy.init_policy_parameters`, ``scaled``):
    LeCun-uniform weights, zero biases, a zero output layer. The privileged height-scan
    reference searches it (`piars.envs.height_scan`)."""
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise ConfigError(f"policy.name=head needs a flat Box observation, got "
                          f"{observation_space}")
    head = PolicyHead(int(observation_space.shape[0]), action_space.low, action_space.high,
                      hidden=tuple(int(h) for h in hidden))
    with torch.no_grad():
        for layer in head.mlp:
            if isinstance(layer, nn.Linear):
                bound = math.sqrt(3.0 / layer.weight.shape[1])
                layer.weight.uniform_(-bound, bound, generator=generator)
                layer.bias.zero_()
        head.mlp[-1].weight.zero_()
    return head
