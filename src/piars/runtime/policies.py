"""Policies that ARS searches, their factory, and the flat view of the searched parameters.

A policy is any ``torch.nn.Module``. ARS perturbs a named subset of its parameters (all of them
for MuJoCo and end-to-end ARS, the head only for PI-ARS); `FlatParameters` reads and writes that
subset as one float64 vector. Policies may define ``act(obs) -> np.ndarray`` as a fast path;
otherwise `actor_for` wraps ``forward`` with tensors.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from piars.errors import ConfigError
from piars.nets.policy import make_visual_policy
from piars.plugins import resolve

PolicyFactory = Callable[..., nn.Module]


class LinearPolicy(nn.Module):
    """a = W x, no bias, W starting at zero (Mania et al. 2018); float64 like their code."""

    def __init__(self, obs_dim: int, act_dim: int, action_low: np.ndarray | None = None,
                 action_high: np.ndarray | None = None, clip_actions: bool = False) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(act_dim, obs_dim, dtype=torch.float64))
        self.clip_actions = clip_actions
        self._low = None if action_low is None else np.asarray(action_low, np.float64)
        self._high = None if action_high is None else np.asarray(action_high, np.float64)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        action = obs.to(torch.float64) @ self.weight.T
        if self.clip_actions and self._low is not None:
            action = torch.clamp(action, torch.as_tensor(self._low), torch.as_tensor(self._high))
        return action

    def act(self, obs: np.ndarray) -> np.ndarray:
        # numpy shares the parameter's memory, so this sees every write through FlatParameters
        action = self.weight.detach().numpy() @ np.asarray(obs, np.float64)
        if self.clip_actions and self._low is not None:
            action = np.clip(action, self._low, self._high)
        return action


def _flat_dim(space: gym.Space, what: str) -> int:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ConfigError(f"policy.name=linear needs a flat Box {what} space, got {space}")
    return int(space.shape[0])


def make_linear_policy(obs_space: gym.Space, action_space: gym.Space,
                       generator: torch.Generator, clip_actions: bool = False) -> nn.Module:
    del generator  # zero initialisation draws nothing
    return LinearPolicy(_flat_dim(obs_space, "observation"), _flat_dim(action_space, "action"),
                        action_space.low, action_space.high, clip_actions)


# name -> factory(obs_space, action_space, generator, **kwargs), or "module:attribute" so that
# a registered policy's module is imported only when it is used.
POLICIES: dict[str, PolicyFactory | str] = {
    "linear": make_linear_policy,
    "visual": make_visual_policy,  # the paper's phi + head
    "head": "piars.nets.head:make_head_policy",  # the head alone, on a flat observation
}


def register_policy(name: str, factory: PolicyFactory | str) -> None:
    POLICIES[name] = factory


def make_policy(name: str, kwargs: Mapping[str, Any], obs_space: gym.Space,
                action_space: gym.Space, generator: torch.Generator) -> nn.Module:
    if name not in POLICIES:
        raise ConfigError(f"policy.name={name!r} is unknown (allowed: {', '.join(POLICIES)})")
    factory = resolve(POLICIES[name], f"policy.name={name!r}")
    try:
        return factory(obs_space, action_space, generator, **dict(kwargs))
    except TypeError as exc:
        raise ConfigError(f"policy.kwargs for policy {name!r} are invalid: {exc}") from None


class FlatParameters:
    """The searched parameters of a module as one float64 vector.

    `searched` lists parameter-name prefixes (``["head."]``); None searches every parameter.
    The order is that of ``module.named_parameters()``, so it is the same in every process.
    """

    def __init__(self, module: nn.Module, searched: Sequence[str] | None = None) -> None:
        named = list(module.named_parameters())
        if searched is None:
            chosen = named
        else:
            chosen = [(n, p) for n, p in named if any(n.startswith(s) for s in searched)]
            unmatched = [s for s in searched if not any(n.startswith(s) for n, _ in named)]
            if unmatched:
                raise ConfigError(
                    f"policy.searched entry {unmatched[0]!r} matches no parameter (allowed "
                    f"prefixes of: {', '.join(n for n, _ in named)})")
        if not chosen:
            raise ConfigError("policy.searched selects no parameters")
        self.names = [n for n, _ in chosen]
        self._params = [p for _, p in chosen]
        self._sizes = [p.numel() for p in self._params]
        self.size = int(sum(self._sizes))

    def get(self) -> np.ndarray:
        return np.concatenate([p.detach().cpu().reshape(-1).double().numpy()
                               for p in self._params])

    def set(self, flat: np.ndarray) -> None:
        if flat.shape != (self.size,):
            raise ValueError(f"flat parameters have shape {flat.shape}, expected ({self.size},)")
        start = 0
        with torch.no_grad():
            for p, n in zip(self._params, self._sizes, strict=True):
                chunk = torch.from_numpy(np.ascontiguousarray(flat[start:start + n]))
                p.copy_(chunk.reshape(p.shape).to(p.dtype))
                start += n


def actor_for(module: nn.Module) -> Callable[[Any], np.ndarray]:
    """A function obs -> action (numpy) for rollouts: `act` if the module has one."""
    act = getattr(module, "act", None)
    if callable(act):
        return act

    def forward(obs: Any) -> np.ndarray:
        with torch.inference_mode():
            if isinstance(obs, Mapping):
                x = {k: torch.as_tensor(np.asarray(v, np.float32)).unsqueeze(0)
                     for k, v in obs.items()}
            else:
                x = torch.as_tensor(np.asarray(obs, np.float32)).unsqueeze(0)
            return module(x).squeeze(0).double().numpy()

    return forward


def policy_state(module: nn.Module) -> dict[str, np.ndarray]:
    """The full state (every parameter and buffer) as numpy arrays, cheap to pickle."""
    return {k: v.detach().cpu().numpy().copy() for k, v in module.state_dict().items()}


def load_policy_state(module: nn.Module, state: Mapping[str, np.ndarray]) -> None:
    module.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in state.items()})
