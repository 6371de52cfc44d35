"""The policy head theta of PI-ARS (paper Appendix A.3): the part ARS searches.

concat(z_t, s^p_t) -> 64 tanh -> 32 tanh -> dim(A), then tanh-squashed to [-1, 1] and rescaled
to the action bounds. Our environments take normalised actions, so their bounds are [-1, 1] and
the rescale is the identity, but any per-dimension bounds work.

A binned head (``bins`` >= 3, beyond the paper) makes some action dimensions a choice over
``bins`` values instead of a regression: the same trunk's last layer emits the regressed
dimensions and one row of logits per binned dimension, and a binned dimension's value is the
softmax-weighted mean of the bin centres in a window around the most likely bin
(`decode_bins`). A squared error averages two equally good answers (stepping short of a gap
and past it) into the gap between them; the argmax picks one of them.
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


def bin_centres(bins: int) -> torch.Tensor:
    """The centres of ``bins`` equal bins over the squashed range [-1, 1], ends included."""
    return torch.linspace(-1.0, 1.0, int(bins))


def decode_bins(logits: torch.Tensor, centres: torch.Tensor, window: int) -> torch.Tensor:
    """(..., K) logits -> (...) values in [-1, 1]: the softmax-weighted mean of the centres of
    the most likely bin and its ``window`` neighbours on each side (inside the range). The
    argmax chooses the mode; the window refines the value within it, so a two-hot target
    (`two_hot`) is decoded exactly."""
    k = logits.shape[-1]
    best = logits.argmax(dim=-1, keepdim=True)
    offsets = torch.arange(-window, window + 1, device=logits.device)
    index = best + offsets
    inside = (index >= 0) & (index < k)
    index = index.clamp(0, k - 1)
    near = logits.gather(-1, index).masked_fill(~inside, float("-inf"))
    weights = torch.softmax(near, dim=-1)
    return (weights * centres[index]).sum(dim=-1)


def two_hot(values: torch.Tensor, bins: int) -> torch.Tensor:
    """(...) values in [-1, 1] -> (..., bins) targets: the weight split between the two
    nearest centres in proportion to closeness, so their weighted mean is the value."""
    position = (values.clamp(-1.0, 1.0) + 1.0) * 0.5 * (bins - 1)
    lower = position.floor().clamp(0, bins - 2)
    upper_weight = (position - lower).unsqueeze(-1)
    lower_index = lower.long().unsqueeze(-1)
    target = torch.zeros(*values.shape, bins, dtype=values.dtype, device=values.device)
    target.scatter_(-1, lower_index, 1.0 - upper_weight)
    target.scatter_add_(-1, lower_index + 1, upper_weight)
    return target


class PolicyHead(nn.Module):
    def __init__(
        self,
        input_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        hidden: Sequence[int] = (64, 32),
        binned: Sequence[int] = (),
        bins: int = 0,
        bin_window: int = 1,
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
        binned = [int(i) for i in binned]
        if int(bins) == 0 and binned:
            binned = []  # bins 0: the plain head, whatever the list says
        if binned:
            if int(bins) < 3 or int(bins) % 2 == 0:
                raise ConfigError(f"policy.action_bins: an odd number >= 3 (the middle bin is "
                                  f"the middle of the range), or 0 for none; got {bins}")
            if len(set(binned)) != len(binned) or not all(0 <= i < low.size for i in binned):
                raise ConfigError(f"policy.binned_actions: distinct action indices in "
                                  f"0..{low.size - 1}, got {binned}")
            if int(bin_window) < 0:
                raise ConfigError(f"policy.bin_window: an integer >= 0, got {bin_window}")
        self.binned = tuple(binned)
        self.bins = int(bins) if binned else 0
        self.bin_window = int(bin_window)
        self.regressed = tuple(i for i in range(self.action_dim) if i not in self.binned)
        self.num_regressed = len(self.regressed)
        self.num_binned = len(self.binned)
        layers: list[nn.Module] = []
        width = self.input_dim
        for h in hidden:
            layers += [nn.Linear(width, int(h)), nn.Tanh()]
            width = int(h)
        # one output layer: the regressed dimensions, then the logits of each binned one
        layers.append(nn.Linear(width, self.num_regressed + self.num_binned * self.bins))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("action_low", torch.as_tensor(low))
        self.register_buffer("action_high", torch.as_tensor(high))
        # Derived from the sizes, so not in the state dict (a plain head's stays as it was).
        order = torch.argsort(torch.as_tensor(self.regressed + self.binned, dtype=torch.long))
        self.register_buffer("action_order", order, persistent=False)
        self.register_buffer("centres", bin_centres(max(self.bins, 1)), persistent=False)

    def outputs(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(squashed regressed dimensions (B, R) in [-1, 1], logits (B, binned dimensions, bins));
        what a supervised loss reads."""
        out = self.mlp(features)
        squashed = torch.tanh(out[:, :self.num_regressed])
        logits = out[:, self.num_regressed:].reshape(out.shape[0], self.num_binned, self.bins)
        return squashed, logits

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if self.bins == 0:
            squashed = torch.tanh(self.mlp(features))  # in [-1, 1]
        else:
            regressed, logits = self.outputs(features)
            chosen = decode_bins(logits, self.centres, self.bin_window)
            squashed = torch.cat([regressed, chosen], dim=-1).index_select(-1, self.action_order)
        return rescale_action(squashed, self.action_low, self.action_high)

    def squash(self, action: torch.Tensor) -> torch.Tensor:
        """Actions within the bounds -> the squashed [-1, 1] values that give them: the
        inverse of the rescale, for targets."""
        return (action - self.action_low) / (self.action_high - self.action_low) * 2.0 - 1.0

    @torch.no_grad()
    def start_at_middle(self) -> None:
        """With a zero output layer, make the middle bin the most likely one (a logit falling
        with the distance from the middle), so a binned head starts at the middle of its range,
        as a zero plain head does."""
        if self.bins == 0:
            return
        bias = self.mlp[-1].bias
        prior = -self.centres.abs()
        bias[self.num_regressed:] = prior.repeat(self.num_binned)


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
