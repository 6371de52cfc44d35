"""The observation encoder phi of PI-ARS (paper Appendix A.1).

phi maps an observation ``{"depth_front", "depth_rear", "proprio"[, "goal"]}`` to a 128-d latent
z_t. Each depth image goes through its own small CNN (phi_v, no weight sharing between cameras);
the two 64-d camera features are concatenated with the proprioceptive state (and the navigation
goal, when there is one), projected linearly to 128 units and squashed with tanh.

Observations are normalised by a running mean and standard deviation held as module buffers, so
the statistics travel with ``state_dict()`` and reach rollout workers with the rest of the policy.
Cameras are optional: with none (the flat-ground task) phi is only the projection of proprio.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from piars.errors import ConfigError
from piars.moments import Moments
from piars.nets.tensors import as_float_tensor
from piars.normalization import NORMALIZER_CLIP, NORMALIZER_MIN_STD, floored_std

PROPRIO_KEY = "proprio"
GOAL_KEY = "goal"
# Cameras come first in this order; any other image key follows in sorted order.
KNOWN_CAMERA_KEYS = ("depth_front", "depth_rear")

ObservationBatch = Mapping[str, "torch.Tensor | np.ndarray"]


def as_observation_dict(observation: Mapping[str, Any] | Any,
                        keys: Iterable[str] | None = None) -> dict[str, Any]:
    """The one flat-to-dict adapter: a flat observation (a MuJoCo Box) becomes
    ``{"proprio": x}``; a dict observation keeps its values (those of `keys`, when given)."""
    if not isinstance(observation, Mapping):
        return {PROPRIO_KEY: observation}
    if keys is None:
        return dict(observation)
    return {key: observation[key] for key in keys}


def order_camera_keys(keys: Iterable[str]) -> tuple[str, ...]:
    """The fixed order in which camera features are concatenated."""
    keys = list(keys)
    known = [k for k in KNOWN_CAMERA_KEYS if k in keys]
    others = sorted(k for k in keys if k not in KNOWN_CAMERA_KEYS)
    return tuple(known + others)


def normalize_observation(value: torch.Tensor, mean: torch.Tensor, std: torch.Tensor,
                          clip: float | None) -> torch.Tensor:
    """(value - mean) / std, cut to [-clip, clip] (none when clip is None), in value's dtype:
    what `ObservationNormalizer` and the exported `piars.nets.policy.DeployablePolicy` apply
    (TorchScript compiles it)."""
    out = (value - mean.to(value.dtype)) / std.to(value.dtype)
    if clip is not None:
        out = out.clamp(-clip, clip)
    return out


class _KeyStatistics(nn.Module):
    """Running count, mean and sum of squared deviations of one observation key (buffers,
    float64), and the variance the forward pass divides by (derived from them by
    `piars.moments.Moments`, or set from outside by ``set_statistics``)."""

    def __init__(self, shape: Sequence[int]) -> None:
        super().__init__()
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("var", torch.ones(tuple(shape), dtype=torch.float64))

    def moments(self) -> Moments:
        return Moments(int(self.count), self.mean.numpy().copy(), self.m2.numpy().copy())

    def assign(self, moments: Moments) -> None:
        self.count.fill_(float(moments.count))
        self.mean.copy_(torch.from_numpy(moments.mean))
        self.m2.copy_(torch.from_numpy(moments.m2))
        self.var.copy_(torch.from_numpy(moments.variance()))


class ObservationNormalizer(nn.Module):
    """Per-element running mean/std normalisation of a dict of observations.

    The statistics only change when ``update`` or ``set_statistics`` is called (on the learner),
    so they are frozen while a policy rolls out. Elements whose standard deviation is below
    ``min_std`` (constant pixels, for example) are divided by ``min_std`` rather than blown up;
    normalised values are clipped to ``[-clip, clip]`` (no clipping when ``clip`` is None). The
    floor is the one rule of every normaliser, `piars.normalization.floored_std` (``min_std``
    None: the legacy rule), shared with the ARS engine's numpy normaliser
    (`piars.normalization.ObservationNormalizer`).
    Before the first update the normaliser is the identity (mean 0, variance 1).
    """

    __jit_unused_properties__ = ["keys"]  # its buffers go into an exported policy, not its code

    def __init__(
        self,
        shapes: Mapping[str, Sequence[int]],
        clip: float | None = NORMALIZER_CLIP,
        min_std: float | None = NORMALIZER_MIN_STD,
    ) -> None:
        super().__init__()
        if clip is not None and not clip > 0:
            raise ConfigError(f"policy.clip_observations: must be > 0 or null, got {clip}")
        if min_std is not None and not min_std > 0:
            raise ConfigError(f"policy.min_std: must be > 0, got {min_std}")
        self.clip = clip
        self.min_std = min_std
        self.shapes = {key: tuple(int(s) for s in shape) for key, shape in shapes.items()}
        self.stats = nn.ModuleDict({key: _KeyStatistics(s) for key, s in self.shapes.items()})

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.shapes)

    def std(self, key: str) -> torch.Tensor:
        """The std this key is divided by: the one rule, `piars.normalization.floored_std`."""
        return torch.from_numpy(floored_std(self.stats[key].var.sqrt().numpy(), self.min_std))

    def normalize(self, key: str, value: torch.Tensor) -> torch.Tensor:
        return normalize_observation(value, self.stats[key].mean, self.std(key), self.clip)

    @torch.no_grad()
    def update(self, batch: ObservationBatch) -> None:
        """Merge the statistics of a batch (leading axis = samples) into the running ones
        (`piars.moments.Moments`: merging batches in a fixed order gives the same result
        however the samples were split)."""
        for key in self.shapes:
            if key not in batch:
                continue
            value = batch[key]
            if isinstance(value, torch.Tensor):
                value = value.detach().cpu().numpy()
            x = np.asarray(value, dtype=np.float64).reshape((-1, *self.shapes[key]))
            if x.shape[0] == 0:
                continue
            moments = self.stats[key].moments()
            moments.update(x)
            self.stats[key].assign(moments)

    @torch.no_grad()
    def set_statistics(
        self,
        key: str,
        mean: torch.Tensor | np.ndarray,
        std: torch.Tensor | np.ndarray,
        count: float = 1.0,
    ) -> None:
        """Overwrite one key's statistics, e.g. from the ARS engine's merged normaliser (its
        std, floored its own way, is divided by as given)."""
        if key not in self.stats:
            raise ConfigError(f"normalizer key: {key!r} is not one of {sorted(self.stats)}")
        stats = self.stats[key]
        stats.mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float64)
                         .reshape(self.shapes[key]))
        stats.var.copy_(torch.as_tensor(np.asarray(std), dtype=torch.float64)
                        .reshape(self.shapes[key]) ** 2)
        stats.count.fill_(float(count))
        stats.m2.copy_(stats.var * max(float(count) - 1.0, 0.0))


class CameraCNN(nn.Module):
    """conv3x3(8) ReLU -> conv3x3(8) ReLU -> flatten -> linear(64) ReLU, no padding, stride 1."""

    def __init__(
        self,
        image_shape: Sequence[int],
        conv_channels: int = 8,
        features: int = 64,
        kernel_size: int = 3,
    ) -> None:
        super().__init__()
        shape = tuple(int(s) for s in image_shape)
        if len(shape) == 2:
            shape = (1, *shape)
        if len(shape) != 3:
            raise ConfigError(f"camera shape: must be (H, W) or (C, H, W), got {image_shape}")
        channels, height, width = shape
        out_h = height - 2 * (kernel_size - 1)
        out_w = width - 2 * (kernel_size - 1)
        if out_h < 1 or out_w < 1:
            raise ConfigError(f"camera shape: image {image_shape} is too small for two "
                              f"{kernel_size}x{kernel_size} convolutions")
        self.image_shape = shape
        self.conv = nn.Sequential(
            nn.Conv2d(channels, conv_channels, kernel_size),
            nn.ReLU(),
            nn.Conv2d(conv_channels, conv_channels, kernel_size),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.linear = nn.Linear(conv_channels * out_h * out_w, features)
        self.features = features

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if image.dim() == 3:  # (B, H, W): one frame, add the channel axis
            image = image.unsqueeze(1)
        return torch.relu(self.linear(self.conv(image)))


class Encoder(nn.Module):
    """phi: observation dict -> z_t (tanh, ``latent_dim`` units).

    ``camera_shapes`` maps each camera key to its image shape, (H, W) or (C, H, W) with frame
    stacking; it may be empty. ``goal_dim`` > 0 adds the ``goal`` key next to proprio.
    """

    __jit_unused_properties__ = ["future_dim"]  # TorchScript compiles `encode_prepared` only

    def __init__(
        self,
        camera_shapes: Mapping[str, Sequence[int]],
        proprio_dim: int,
        goal_dim: int = 0,
        latent_dim: int = 128,
        conv_channels: int = 8,
        camera_features: int = 64,
        normalize: bool = True,
        clip_observations: float | None = NORMALIZER_CLIP,
        min_std: float = NORMALIZER_MIN_STD,
    ) -> None:
        super().__init__()
        if proprio_dim < 1:
            raise ConfigError(f"observation.proprio: need at least 1 dimension, got {proprio_dim}")
        if goal_dim < 0:
            raise ConfigError(f"observation.goal: dimension must be >= 0, got {goal_dim}")
        if latent_dim < 1:
            raise ConfigError(f"policy.latent_dim: must be >= 1, got {latent_dim}")
        self.camera_keys = order_camera_keys(camera_shapes)
        self.proprio_dim = int(proprio_dim)
        self.goal_dim = int(goal_dim)
        self.latent_dim = int(latent_dim)
        self.normalize = bool(normalize)
        shapes: dict[str, tuple[int, ...]] = {
            key: tuple(int(s) for s in camera_shapes[key]) for key in self.camera_keys
        }
        shapes[PROPRIO_KEY] = (self.proprio_dim,)
        if self.goal_dim:
            shapes[GOAL_KEY] = (self.goal_dim,)
        self.observation_shapes = shapes
        self.normalizer = ObservationNormalizer(shapes, clip=clip_observations, min_std=min_std)
        self.cnns = nn.ModuleDict({
            key: CameraCNN(shapes[key], conv_channels=conv_channels, features=camera_features)
            for key in self.camera_keys
        })
        self.vision_dim = camera_features * len(self.camera_keys)
        self.projection = nn.Linear(self.vision_dim + self.proprio_dim + self.goal_dim, latent_dim)

    # -- pieces -----------------------------------------------------------------------------
    def prepare(self, obs: ObservationBatch) -> dict[str, torch.Tensor]:
        """Tensors (float32) of the keys phi uses, normalised when normalisation is on."""
        out: dict[str, torch.Tensor] = {}
        for key in self.observation_shapes:
            if key not in obs:
                raise ConfigError(f"observation: key {key!r} missing; expected keys "
                                  f"{sorted(self.observation_shapes)}")
            value = as_float_tensor(obs[key])
            out[key] = self.normalizer.normalize(key, value) if self.normalize else value
        return out

    def vision_features(self, prepared: dict[str, torch.Tensor]) -> torch.Tensor:
        """phi_v: the concatenated camera features z^v_t, (B, 64 * cameras); (B, 0) if none."""
        features: list[torch.Tensor] = []
        for key, cnn in self.cnns.items():  # camera_keys order; TorchScript unrolls the loop
            features.append(cnn(prepared[key]))
        if len(features) == 0:
            return prepared["proprio"].new_zeros((prepared["proprio"].shape[0], 0))
        return torch.cat(features, dim=-1)

    def project(self, prepared: dict[str, torch.Tensor], z_v: torch.Tensor) -> torch.Tensor:
        # the keys PROPRIO_KEY and GOAL_KEY as literals: TorchScript reads no module globals
        parts = [z_v, prepared["proprio"]]
        if self.goal_dim > 0:
            parts.append(prepared["goal"])
        return torch.tanh(self.projection(torch.cat(parts, dim=-1)))

    def encode_prepared(self, prepared: dict[str, torch.Tensor]) -> torch.Tensor:
        """z_t of prepared (normalised) tensors: the part of phi that TorchScript compiles."""
        return self.project(prepared, self.vision_features(prepared))

    def encode(self, obs: ObservationBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """(z_t, normalised proprio): the head takes both."""
        prepared = self.prepare(obs)
        return self.encode_prepared(prepared), prepared[PROPRIO_KEY]

    @torch.jit.unused  # dict of numpy or tensors; an exported policy calls `encode_prepared`
    def forward(self, obs: ObservationBatch) -> torch.Tensor:
        return self.encode(obs)[0]

    @property
    def future_dim(self) -> int:
        return self.vision_dim if self.camera_keys else self.proprio_dim

    def future_features(self, obs: ObservationBatch) -> torch.Tensor:
        """The input of the future MLP h: phi_v(s^v_{t+k}), detached (the paper's stopgrad).

        Without cameras there is no visual future, so the normalised proprio of s_{t+k} stands
        in for it; this keeps PI usable on the flat-ground task (a documented deviation).
        """
        with torch.no_grad():
            prepared = self.prepare(obs)
            if self.camera_keys:
                return self.vision_features(prepared).detach()
            return prepared[PROPRIO_KEY].detach()


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@torch.no_grad()
def init_parameters(module: nn.Module, generator: torch.Generator) -> None:
    """Re-draw every Linear/Conv2d parameter from ``generator``.

    Same distribution as PyTorch's default (uniform in +-1/sqrt(fan_in) for weights and
    biases), but seeded by the generator passed in rather than the global one.
    """
    for layer in module.modules():
        if isinstance(layer, nn.Linear | nn.Conv2d):
            fan_in = layer.weight[0].numel()
            bound = 1.0 / math.sqrt(fan_in) if fan_in > 0 else 0.0
            layer.weight.uniform_(-bound, bound, generator=generator)
            if layer.bias is not None:
                layer.bias.uniform_(-bound, bound, generator=generator)
