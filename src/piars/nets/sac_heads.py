"""The SAC actor and twin critics (paper Sec. IV-D, Appendix A.5), and the identity phi.

- `GaussianHead`: the paper's policy head with a 2 dim(A) output, the mean and log-std
  (clamped to [log_std_min, log_std_max]) of a Gaussian over the pre-tanh action u;
  a = tanh(u), and `squashed_log_prob` is log pi(a). tanh of the mean is the paper's head.
- `TwinQ`: two independent Q(z, a) ReLU MLPs.
- `IdentityEncoder`: phi = the flat (optionally normalised) observation, no parameters, with
  the interface of `piars.nets.encoder.Encoder`: with 256-256 ReLU actor and critics these are
  stable-baselines3's default ``MlpPolicy`` networks.
`piars.algos.sac.SACAgent` builds them and trains them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn
from torch.nn import functional as F

from piars.nets.encoder import PROPRIO_KEY, NormalizerBuffers, ObservationBatch
from piars.nets.tensors import as_float_tensor
from piars.normalization import NORMALIZER_CLIP, NORMALIZER_MIN_STD


class IdentityEncoder(nn.Module):
    """phi = the flat (normalised) observation; no parameters. Same interface as `Encoder`."""

    def __init__(self, proprio_dim: int, normalize: bool = True,
                 clip_observations: float | None = NORMALIZER_CLIP,
                 min_std: float = NORMALIZER_MIN_STD) -> None:
        super().__init__()
        self.proprio_dim = int(proprio_dim)
        self.latent_dim = self.proprio_dim
        self.camera_keys: tuple[str, ...] = ()
        self.observation_shapes = {PROPRIO_KEY: (self.proprio_dim,)}
        self.normalize = bool(normalize)
        self.normalizer = NormalizerBuffers(self.observation_shapes, clip=clip_observations,
                                            min_std=min_std)
        self.future_dim = self.proprio_dim

    def prepared(self, obs: ObservationBatch) -> torch.Tensor:
        value = as_float_tensor(obs[PROPRIO_KEY])
        return self.normalizer.normalize(PROPRIO_KEY, value) if self.normalize else value

    def encode(self, obs: ObservationBatch) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.prepared(obs)
        return z, z.new_zeros((z.shape[0], 0))  # z already is the observation

    def forward(self, obs: ObservationBatch) -> torch.Tensor:
        return self.encode(obs)[0]

    def future_features(self, obs: ObservationBatch) -> torch.Tensor:
        with torch.no_grad():
            return self.prepared(obs).detach()


def _mlp(input_dim: int, hidden: Sequence[int], output_dim: int, activation: str) -> nn.Sequential:
    act = nn.Tanh if activation == "tanh" else nn.ReLU
    layers: list[nn.Module] = []
    width = int(input_dim)
    for h in hidden:
        layers += [nn.Linear(width, int(h)), act()]
        width = int(h)
    layers.append(nn.Linear(width, int(output_dim)))
    return nn.Sequential(*layers)


class GaussianHead(nn.Module):
    """The paper's head with a 2 dim(A) output: (mean, log-std) of the pre-tanh action."""

    def __init__(self, input_dim: int, action_dim: int, hidden: Sequence[int],
                 activation: str = "tanh", log_std_min: float = -20.0,
                 log_std_max: float = 2.0) -> None:
        super().__init__()
        self.action_dim = int(action_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.mlp = _mlp(input_dim, self.hidden, 2 * self.action_dim, activation)
        self.log_std_min = float(log_std_min)
        self.log_std_max = float(log_std_max)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.mlp(features)
        mean, log_std = out[..., :self.action_dim], out[..., self.action_dim:]
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)


class TwinQ(nn.Module):
    """Two independent Q(z, a) MLPs."""

    def __init__(self, latent_dim: int, action_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.q1 = _mlp(latent_dim + action_dim, hidden, 1, "relu")
        self.q2 = _mlp(latent_dim + action_dim, hidden, 1, "relu")

    def forward(self, z: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor,
                                                                     torch.Tensor]:
        x = torch.cat([z, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


def squashed_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(u)) for u ~ N(mean, exp(log_std)), summed over action dimensions.

    The tanh correction log(1 - tanh(u)^2) is written as 2 (log 2 - u - softplus(-2u)), which
    stays finite when |u| is large (where 1 - tanh(u)^2 underflows).
    """
    gaussian = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std
                - 0.5 * math.log(2.0 * math.pi)).sum(-1)
    correction = (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
    return gaussian - correction
