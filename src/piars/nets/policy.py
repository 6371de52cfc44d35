"""The full PI-ARS policy: encoder phi followed by the head theta, as one ``nn.Module``.

The same network serves PI-ARS (ARS searches ``head.*`` only), end-to-end ARS (ARS searches
every parameter) and the SAC actors. ``build_policy`` makes it from a small config and the
environment's spaces; observation normalisation statistics are buffers, not parameters, so
ARS never perturbs them.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from piars.errors import ConfigError
from piars.nets.encoder import (
    GOAL_KEY,
    PROPRIO_KEY,
    Encoder,
    ObservationBatch,
    as_observation_dict,
    init_parameters,
    parameter_count,
)
from piars.nets.head import PolicyHead
from piars.nets.tensors import as_float_tensor
from piars.normalization import (
    FLAT_KEY,
    NORMALIZER_CLIP,
    NORMALIZER_MIN_STD,
    NormalizerSnapshot,
    ObservationNormalizer,
    normalize,
)

# The foothold x and z offsets of the legs FR, FL, RR, RL in the 20-d command (docs/ENV_API.md).
FOOTHOLD_XZ_ACTIONS = (0, 3, 6, 9, 2, 5, 8, 11)
# Names of the parameter subsets that ARS can search.
SEARCH_SUBSETS = ("head", "all")
# Parameter initialisations; see `init_policy_parameters`.
INIT_SCHEMES = ("scaled", "torch")


@dataclass
class VisualPolicyConfig:
    """Sizes of the paper's network (Appendix A); the defaults are the paper's."""

    latent_dim: int = 128
    conv_channels: int = 8
    camera_features: int = 64
    head_hidden: tuple[int, ...] = (64, 32)
    normalize_observations: bool = True
    clip_observations: float | None = NORMALIZER_CLIP
    min_std: float = NORMALIZER_MIN_STD
    init: str = "scaled"
    # Beyond the paper: the action dimensions in ``binned_actions`` chosen over
    # ``action_bins`` values (odd, >= 3; 0: every dimension regressed, the paper's head),
    # decoded by the mean of the bins within ``bin_window`` of the most likely one
    # (`piars.nets.head.decode_bins`). The default list: each leg's foothold x and z offset.
    action_bins: int = 0
    binned_actions: tuple[int, ...] = FOOTHOLD_XZ_ACTIONS
    bin_window: int = 1

    def validate(self) -> None:
        if self.init not in INIT_SCHEMES:
            raise ConfigError(f"policy.init: {self.init!r}; allowed: {', '.join(INIT_SCHEMES)}")
        for name in ("latent_dim", "conv_channels", "camera_features"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"policy.{name}: must be an integer >= 1, "
                                  f"got {getattr(self, name)}")
        if len(self.head_hidden) == 0 or any(int(h) < 1 for h in self.head_hidden):
            raise ConfigError(f"policy.head_hidden: a non-empty list of sizes >= 1, "
                              f"got {self.head_hidden}")
        bins = self.action_bins
        if not isinstance(bins, int) or isinstance(bins, bool) or bins < 0 or (
                bins != 0 and (bins < 3 or bins % 2 == 0)):
            raise ConfigError(f"policy.action_bins: 0 (no binned dimension) or an odd integer "
                              f">= 3, got {bins!r}")
        if bins and not self.binned_actions:
            raise ConfigError("policy.binned_actions: a non-empty list of action indices "
                              "when policy.action_bins > 0")
        if not isinstance(self.bin_window, int) or self.bin_window < 0:
            raise ConfigError(f"policy.bin_window: an integer >= 0, got {self.bin_window!r}")


def _config_fields(policy_kwargs: Mapping[str, object]) -> dict[str, object]:
    """``policy.kwargs`` checked against VisualPolicyConfig's fields, YAML lists made tuples."""
    fields = set(VisualPolicyConfig.__dataclass_fields__)
    unknown = sorted(set(policy_kwargs) - fields)
    if unknown:
        raise ConfigError(f"policy.kwargs: unknown {unknown}; allowed: {', '.join(sorted(fields))}")
    values = dict(policy_kwargs)
    for name in ("head_hidden", "binned_actions"):
        if name in values:
            try:
                values[name] = tuple(int(h) for h in values[name])  # YAML gives a list
            except (TypeError, ValueError):
                raise ConfigError(f"policy.kwargs.{name}: a list of integers, got "
                                  f"{values[name]!r}") from None
    return values


# policy.name values that mean the paper's network; "linear" is the Config default ("not set").
VISUAL_POLICY_NAMES = ("visual", "linear")


def visual_policy_config(policy_name: str, policy_kwargs: Mapping[str, object], algo: str,
                         **fixed: object) -> VisualPolicyConfig:
    """The paper's network from ``policy.kwargs`` (VisualPolicyConfig fields), validated.

    ``fixed`` sets fields the algorithm decides (PI-ARS: ``normalize_observations=False``,
    because the ARS engine already normalises).
    """
    if policy_name not in VISUAL_POLICY_NAMES:
        raise ConfigError(f"policy.name={policy_name!r}: algo={algo} uses the paper's network "
                          f"(allowed: visual)")
    values = _config_fields(policy_kwargs)
    values.update(fixed)
    network = VisualPolicyConfig(**values)
    network.validate()
    return network


class VisualPolicy(nn.Module):
    """obs dict -> action. ``encoder`` is phi, ``head`` is theta."""

    def __init__(self, encoder: Encoder, head: PolicyHead, flat_observation: bool = False) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = head
        # A flat Box observation (MuJoCo) is treated as {"proprio": obs}.
        self.flat_observation = flat_observation

    @torch.jit.unused  # numpy or dicts; an exported policy calls `forward_prepared`
    def forward(self, obs: ObservationBatch | torch.Tensor | np.ndarray) -> torch.Tensor:
        """A batch of observations (leading axis = batch) -> (B, action_dim)."""
        return self.forward_prepared(self.encoder.prepare(as_observation_dict(obs)))

    def forward_prepared(self, prepared: dict[str, torch.Tensor]) -> torch.Tensor:
        """Prepared (normalised, float32) tensors -> (B, action_dim): phi, then theta; the one
        forward pass of training, evaluation and the exported file (`deployable`)."""
        z = self.encoder.encode_prepared(prepared)
        return self.head(torch.cat([z, prepared["proprio"]], dim=-1))  # PROPRIO_KEY

    @torch.inference_mode()
    def act(self, obs: Mapping[str, np.ndarray] | np.ndarray) -> np.ndarray:
        """One unbatched observation (numpy) -> one action (numpy float32)."""
        obs = as_observation_dict(obs)
        batch = {key: as_float_tensor(value).unsqueeze(0)
                 for key, value in obs.items() if key in self.encoder.observation_shapes}
        return self.forward(batch)[0].numpy()

    @torch.no_grad()
    def absorb_normalizer(self, normalizer: ObservationNormalizer) -> None:
        """Take the ARS engine's normaliser (its statistics, clip and min_std) into the
        encoder's buffers and switch internal normalisation on, so that the policy alone
        normalises by the statistics and the rule the rollouts did (in its own dtype)."""
        moments = normalizer.moments
        if self.flat_observation and FLAT_KEY in moments:  # the engine's key for a flat one
            moments = {PROPRIO_KEY: moments[FLAT_KEY]}
        self.encoder.normalizer.load(
            ObservationNormalizer(normalizer.clip, normalizer.min_std, moments))
        self.encoder.normalize = True

    def deployable(self, snapshot: NormalizerSnapshot | None = None,
                   frame_stack: int = 1) -> DeployablePolicy:
        """This network as a frozen TorchScript-able module for a robot (`DeployablePolicy`):
        ``snapshot`` is the ARS engine's frozen normaliser that the rollouts normalised with;
        without one the encoder's own statistics are used when it normalises (else none)."""
        return DeployablePolicy(self, snapshot, frame_stack).eval()

    def searched_parameter_names(self, subset: str) -> list[str]:
        """Names (as in ``named_parameters``) of the parameters ARS searches for a subset."""
        if subset not in SEARCH_SUBSETS:
            raise ConfigError(f"search subset: {subset!r}; allowed: {', '.join(SEARCH_SUBSETS)}")
        prefix = "head." if subset == "head" else ""
        return [name for name, _ in self.named_parameters() if name.startswith(prefix)]

    def parameter_counts(self) -> dict[str, int]:
        counts = {f"encoder.cnn.{key}": parameter_count(cnn)
                  for key, cnn in self.encoder.cnns.items()}
        counts["encoder.projection"] = parameter_count(self.encoder.projection)
        counts["encoder"] = parameter_count(self.encoder)
        counts["head"] = parameter_count(self.head)
        counts["total"] = parameter_count(self)
        return counts


# The cameras of an exported policy, in the order of its arguments.
DEPLOY_CAMERA_KEYS = ("depth_front", "depth_rear")


class DeployablePolicy(nn.Module):
    """Processed depth frames and raw proprio -> the high-level command; TorchScript-able.

    ``command = module(depth_front, depth_rear, proprio[, goal])``, one time step, unbatched:
    ``depth_front``, ``depth_rear``: (24, 32) frames from `piars.envs.depth.process_depth`, or
    (C, 24, 32) stacks oldest first for policies trained on C-frame stacks; ``proprio``: (48,) as
    in `piars.envs.locomotion_env`; ``goal``: (2,) for navigation policies, else None. Output:
    the command (20,) within the action bounds. It normalises each input as the rollouts did (in
    float64, the frozen statistics as buffers) and runs the network's own `forward_prepared`.
    Build it with `VisualPolicy.deployable`.
    """

    def __init__(
        self,
        network: VisualPolicy,
        snapshot: NormalizerSnapshot | None = None,
        frame_stack: int = 1,
    ) -> None:
        super().__init__()
        encoder = network.encoder
        if tuple(encoder.camera_keys) != DEPLOY_CAMERA_KEYS:
            raise ConfigError(f"export: the policy must see the two cameras "
                              f"{DEPLOY_CAMERA_KEYS}, it sees {tuple(encoder.camera_keys)}")
        self.frame_stack = int(frame_stack)
        self.proprio_dim = int(encoder.proprio_dim)
        self.goal_dim = int(encoder.goal_dim)
        # Statistics, float64 as in the rollouts: the engine's frozen snapshot, else the
        # encoder's own when it normalises; a key without statistics passes through.
        if snapshot is None and encoder.normalize:
            snapshot = encoder.normalizer.snapshot()
        stats: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        used_clip = None
        for key, shape in encoder.observation_shapes.items():
            key_mean = torch.zeros(shape, dtype=torch.float64)
            key_std = torch.ones(shape, dtype=torch.float64)
            if snapshot is not None and key in snapshot.mean:
                key_mean = torch.as_tensor(np.asarray(snapshot.mean[key]), dtype=torch.float64)
                key_std = torch.as_tensor(np.asarray(snapshot.std[key]), dtype=torch.float64)
                used_clip = snapshot.clip
            stats[key] = (key_mean.reshape(shape), key_std.reshape(shape))
        self.clip = float(used_clip) if used_clip is not None else -1.0  # -1: no clipping
        for name, key in (("front", "depth_front"), ("rear", "depth_rear"),
                          ("proprio", PROPRIO_KEY), ("goal", GOAL_KEY)):
            key_mean, key_std = stats.get(key, (torch.zeros(1, dtype=torch.float64),
                                                torch.ones(1, dtype=torch.float64)))
            self.register_buffer(f"{name}_mean", key_mean)
            self.register_buffer(f"{name}_std", key_std)
        frozen = copy.deepcopy(network).float().eval()
        frozen.requires_grad_(False)  # inference only: outputs convert to numpy directly
        frozen.encoder.normalize = False  # normalised here, in float64, as the rollouts did
        self.network = frozen

    def _normalize(self, x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        clip: float | None = None
        if self.clip > 0:
            clip = self.clip
        return normalize(x.to(torch.float64), mean, std, clip).to(torch.float32)

    def forward(self, depth_front: torch.Tensor, depth_rear: torch.Tensor,
                proprio: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        if proprio.shape[-1] != self.proprio_dim:
            raise ValueError(f"proprio: expected {self.proprio_dim} values")
        if depth_front.dim() == 2:  # one (24, 32) frame: the channel axis of (1, 24, 32)
            depth_front = depth_front.unsqueeze(0)
            depth_rear = depth_rear.unsqueeze(0)
        # PROPRIO_KEY and GOAL_KEY as literals: TorchScript reads no module globals
        prepared: dict[str, torch.Tensor] = {
            "depth_front": self._normalize(depth_front, self.front_mean,
                                           self.front_std).unsqueeze(0),
            "depth_rear": self._normalize(depth_rear, self.rear_mean,
                                          self.rear_std).unsqueeze(0),
            "proprio": self._normalize(proprio.reshape(1, -1), self.proprio_mean,
                                       self.proprio_std),
        }
        if self.goal_dim > 0:
            if goal is None:
                raise ValueError("goal: this policy needs the (2,) goal vector")
            prepared["goal"] = self._normalize(goal.reshape(1, -1), self.goal_mean,
                                               self.goal_std)
        return self.network.forward_prepared(prepared)[0]


def observation_shapes(observation_space: gym.Space | Mapping) -> tuple[dict[str, tuple], bool]:
    """Shapes per key from a Gymnasium Dict/Box space or a plain {key: shape} mapping.

    Returns (shapes, flat): flat is True for a Box space, which becomes {"proprio": shape}.
    """
    if isinstance(observation_space, gym.spaces.Box):
        if len(observation_space.shape) != 1:
            raise ConfigError(f"observation space: a flat Box must be 1-d, got "
                              f"{observation_space.shape}")
        return {PROPRIO_KEY: tuple(observation_space.shape)}, True
    if isinstance(observation_space, gym.spaces.Dict):
        return {key: tuple(space.shape) for key, space in observation_space.spaces.items()}, False
    if isinstance(observation_space, Mapping):
        return {key: tuple(getattr(v, "shape", v)) for key, v in observation_space.items()}, False
    raise ConfigError(f"observation space: expected a gymnasium Box or Dict, got "
                      f"{type(observation_space).__name__}")


def build_encoder(config: VisualPolicyConfig, shapes: Mapping[str, tuple]) -> Encoder:
    if PROPRIO_KEY not in shapes:
        raise ConfigError(f"observation space: needs a {PROPRIO_KEY!r} key, got {sorted(shapes)}")
    camera_shapes = {key: shape for key, shape in shapes.items()
                     if key not in (PROPRIO_KEY, GOAL_KEY)}
    for key, shape in camera_shapes.items():
        if len(shape) not in (2, 3):
            raise ConfigError(f"observation space: key {key!r} has shape {shape}; images are "
                              f"(H, W) or (C, H, W); other keys allowed: {PROPRIO_KEY}, {GOAL_KEY}")
    goal_dim = int(np.prod(shapes[GOAL_KEY])) if GOAL_KEY in shapes else 0
    return Encoder(
        camera_shapes,
        proprio_dim=int(np.prod(shapes[PROPRIO_KEY])),
        goal_dim=goal_dim,
        latent_dim=config.latent_dim,
        conv_channels=config.conv_channels,
        camera_features=config.camera_features,
        normalize=config.normalize_observations,
        clip_observations=config.clip_observations,
        min_std=config.min_std,
    )


def build_policy(
    config: VisualPolicyConfig,
    observation_space: gym.Space | Mapping,
    action_space: gym.spaces.Box,
    generator: torch.Generator,
) -> VisualPolicy:
    """The paper's policy for these spaces, with parameters drawn from ``generator``."""
    config.validate()
    if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
        raise ConfigError(f"action space: expected a 1-d gymnasium Box, got {action_space}")
    shapes, flat = observation_shapes(observation_space)
    # Module construction draws from the global generator; keep it untouched and re-draw below.
    with torch.random.fork_rng(devices=[]):
        encoder = build_encoder(config, shapes)
        head = PolicyHead(config.latent_dim + encoder.proprio_dim, action_space.low,
                          action_space.high, hidden=config.head_hidden,
                          binned=config.binned_actions, bins=config.action_bins,
                          bin_window=config.bin_window)
        policy = VisualPolicy(encoder, head, flat_observation=flat)
    init_policy_parameters(policy, generator, config.init)
    return policy


@torch.no_grad()
def init_policy_parameters(policy: VisualPolicy, generator: torch.Generator, scheme: str) -> None:
    """Draw the policy's parameters from ``generator``.

    ``torch``: PyTorch's default, uniform in +-1/sqrt(fan_in) for weights and biases. It
    shrinks the signal by about sqrt(6) per ReLU layer, so the camera features reach z_t about
    15x weaker than the normalised proprio, and ARS on the head alone barely sees the images.
    ``scaled`` (default): He-uniform weights (variance 2/fan_in) for the CNN layers, which
    feed ReLUs; LeCun-uniform (variance 1/fan_in) for the tanh layers (projection and head);
    zero biases; and a zero output layer, so the policy starts at the middle of the action
    bounds (the nominal gait in our environments), as ARS starts linear policies at zero
    (a binned head: with the middle bin the most likely, `PolicyHead.start_at_middle`).
    The paper does not state its initialisation.
    """
    if scheme not in INIT_SCHEMES:
        raise ConfigError(f"policy.init: {scheme!r}; allowed: {', '.join(INIT_SCHEMES)}")
    if scheme == "torch":
        init_parameters(policy, generator)
        return
    for name, layer in policy.named_modules():
        if not isinstance(layer, nn.Linear | nn.Conv2d):
            continue
        gain = math.sqrt(2.0) if name.startswith("encoder.cnns.") else 1.0
        layer.weight.uniform_(-gain * math.sqrt(3.0 / layer.weight[0].numel()),
                              gain * math.sqrt(3.0 / layer.weight[0].numel()),
                              generator=generator)
        if layer.bias is not None:
            layer.bias.zero_()
    policy.head.mlp[-1].weight.zero_()
    policy.head.start_at_middle()


def make_visual_policy(
    observation_space: gym.Space,
    action_space: gym.spaces.Box,
    generator: torch.Generator,
    config: VisualPolicyConfig | None = None,
    **kwargs: object,
) -> VisualPolicy:
    """Factory in the ARS engine's form ``(obs_space, action_space, generator, **kwargs)``.

    kwargs are `VisualPolicyConfig` fields (``policy.kwargs`` in a run config), or ``config``
    a whole `VisualPolicyConfig` (the trainers pass that: unpickling it in a spawned worker
    imports this module, which registers the ``visual`` policy name there too).
    """
    values = _config_fields(kwargs)
    if config is not None:
        config = dataclasses.replace(config, **values)
    else:
        config = VisualPolicyConfig(**values)
    return build_policy(config, observation_space, action_space, generator)
