"""The observation encoder phi of PI-ARS (paper Appendix A.1).

phi maps an observation ``{"depth_front", "depth_rear", "proprio"[, "goal"]}`` to a 128-d latent
z_t. Each depth image goes through its own small CNN (phi_v, no weight sharing between cameras);
the two 64-d camera features are concatenated with the proprioceptive state (and the navigation
goal, when there is one), projected linearly to 128 units and squashed with tanh.

Observations are normalised by a running mean and standard deviation (`piars.normalization`)
held as module buffers (`NormalizerBuffers`), so the statistics travel with ``state_dict()`` and
reach rollout workers with the rest of the policy.
Cameras are optional: with none (the flat-ground task) phi is only the projection of proprio.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from piars.errors import CheckpointError, ConfigError
from piars.moments import Moments
from piars.nets.tensors import as_float_tensor
from piars.normalization import (
    NORMALIZER_CLIP,
    NORMALIZER_MIN_STD,
    NormalizerSnapshot,
    ObservationNormalizer,
    normalize,
)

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


class _KeyBuffers(nn.Module):
    """One observation key's running count, mean and sum of squared deviations (float64
    buffers): the state of its `piars.moments.Moments`."""

    def __init__(self, shape: Sequence[int]) -> None:
        super().__init__()
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(tuple(shape), dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(tuple(shape), dtype=torch.float64))

    def moments(self) -> Moments:
        return Moments(int(self.count), self.mean.numpy().copy(), self.m2.numpy().copy())

    def assign(self, moments: Moments) -> None:
        # in place: SAC keeps references to the buffers (its target encoder copies them)
        self.count.fill_(float(moments.count))
        self.mean.copy_(torch.from_numpy(moments.mean))
        self.m2.copy_(torch.from_numpy(moments.m2))


def upgrade_normalizer_state(state: dict[str, Any], prefix: str = "") -> None:
    """The one conversion of a `NormalizerBuffers` state written before it held only count,
    mean and m2 (up to commit 4d55f78), in place; ``prefix`` is the module's in `state`. Each
    key's ``var`` buffer, m2 / (n - 1) (1 below two samples) rewritten with every update, goes:
    the std is derived from count and m2 as it was. A ``var`` that is not that raises
    CheckpointError rather than being replaced by another divisor (``set_statistics`` of those
    versions, behind ``VisualPolicy.absorb_normalizer``, wrote one; no piars code saved it)."""
    head = prefix + "stats."
    for name in [n for n in state if n.startswith(head) and n.endswith(".var")]:
        base = name[:-len("var")]  # prefix + "stats.<key>."
        moments = Moments(int(np.asarray(state[base + "count"])),
                          np.asarray(state[base + "mean"]),
                          np.asarray(state[base + "m2"], np.float64))
        if not np.array_equal(np.asarray(state[name]), moments.variance()):
            raise CheckpointError(f"normaliser state {name!r}: not m2 / (n - 1) of its count "
                                  "and m2 (set from outside); no conversion keeps its divisor")
        del state[name]


def upgrade_network_state(network: nn.Module, state: Mapping[str, Any]) -> dict[str, Any]:
    """`state` (a ``state_dict()`` or a `piars.runtime.policies.policy_state` of `network`,
    perhaps written by an earlier piars) in the current format: `upgrade_normalizer_state` for
    each `NormalizerBuffers` in `network` (``load_state_dict`` does this by itself)."""
    state = dict(state)
    for name, module in network.named_modules():
        if isinstance(module, NormalizerBuffers):
            upgrade_normalizer_state(state, f"{name}." if name else "")
    return state


class NormalizerBuffers(nn.Module):
    """A network's observation normaliser: the state of a `piars.normalization.
    ObservationNormalizer` (count, mean and m2 per key, float64 buffers under
    ``stats.<key>``), so that the statistics travel with ``state_dict()``; the statistics and
    the rule are that class's (`normalizer`), this module only holds them.

    They change only on ``update`` or ``load`` (on the learner), so they are frozen while a
    policy rolls out. Before the first update the normaliser is mean 0 and std 1 (still
    clipped at ``clip``). States written with an earlier ``var`` buffer per key load through
    `upgrade_normalizer_state`.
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
        self.stats = nn.ModuleDict({key: _KeyBuffers(s) for key, s in self.shapes.items()})

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self.shapes)

    def normalizer(self, keys: Iterable[str] | None = None) -> ObservationNormalizer:
        """An `ObservationNormalizer` of a copy of these statistics (of `keys`, else all)."""
        keys = self.shapes if keys is None else keys
        return ObservationNormalizer(self.clip, self.min_std,
                                     {key: self.stats[key].moments() for key in keys})

    @torch.no_grad()
    def load(self, normalizer: ObservationNormalizer) -> None:
        """Take `normalizer`'s statistics (of the keys it has and this module holds), clip and
        min_std."""
        for key, moments in normalizer.moments.items():
            if key in self.stats:
                self.stats[key].assign(moments)
        self.clip = normalizer.clip
        self.min_std = normalizer.min_std

    def snapshot(self) -> NormalizerSnapshot:
        return self.normalizer().snapshot()

    def std(self, key: str) -> torch.Tensor:
        """The std this key is divided by (float64): `ObservationNormalizer.std`."""
        return torch.from_numpy(self.normalizer((key,)).std(key))

    def normalize(self, key: str, value: torch.Tensor) -> torch.Tensor:
        """`piars.normalization.normalize` in value's dtype."""
        mean, std = self.stats[key].mean.to(value.dtype), self.std(key).to(value.dtype)
        return normalize(value, mean, std, self.clip)

    @torch.no_grad()
    def update(self, batch: ObservationBatch) -> None:
        """Merge the statistics of a batch (leading axis = samples) into the running ones
        (`ObservationNormalizer.update`)."""
        rows: dict[str, np.ndarray] = {}
        for key, shape in self.shapes.items():
            if key in batch:
                value = batch[key]
                if isinstance(value, torch.Tensor):
                    value = value.detach().cpu().numpy()
                rows[key] = np.asarray(value, dtype=np.float64).reshape((-1, *shape))
        normalizer = self.normalizer(rows)
        normalizer.update(rows)
        self.load(normalizer)

    def _load_from_state_dict(self, state_dict: dict[str, Any], prefix: str,
                              *args: Any, **kwargs: Any) -> None:
        upgrade_normalizer_state(state_dict, prefix)  # states written with a var buffer
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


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
        self.normalizer = NormalizerBuffers(shapes, clip=clip_observations, min_std=min_std)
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
