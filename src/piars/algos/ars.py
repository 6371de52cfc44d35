"""Augmented Random Search (Mania, Guy and Recht 2018): the update step `ars_update`, optimisers.

V1 and V2 use every direction, V1-t and V2-t the top b by max(R+, R-); V2 and V2-t normalise
observations (that lives in the rollouts, see piars.normalization). Every variant divides the
step by the standard deviation sigma_R of the 2b returns it uses:

    theta <- theta + alpha / (b * sigma_R) * sum_k (R+_k - R-_k) delta_k

alpha is `step_size`; the perturbations are theta +- nu * delta_k with nu = `noise_std`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from piars.errors import ConfigError
from piars.runtime.noise import NoiseTable

# Below this the returns are taken as equal and the step is not rescaled (avoids 0/0).
MIN_RETURN_STD = 1e-8


def uses_normalization(variant: str) -> bool:
    return variant in ("V2", "V2-t")


def select_top(returns_pos: np.ndarray, returns_neg: np.ndarray, top: int) -> np.ndarray:
    """Indices of the `top` directions with the largest max(R+, R-), best first.

    A stable sort keeps ties in direction order, so the choice is deterministic.
    """
    score = np.maximum(returns_pos, returns_neg)
    return np.argsort(-score, kind="stable")[:top]


@dataclass(frozen=True)
class StepWeights:
    """The weight of each chosen direction in the update, and what went into it."""

    indices: np.ndarray   # chosen directions, best first
    weights: np.ndarray   # (R+ - R-) / (b * sigma_R) for each chosen direction
    return_std: float     # sigma_R of the 2b returns used


def step_weights(returns_pos: np.ndarray, returns_neg: np.ndarray, top: int) -> StepWeights:
    returns_pos = np.asarray(returns_pos, np.float64)
    returns_neg = np.asarray(returns_neg, np.float64)
    idx = select_top(returns_pos, returns_neg, top)
    used = np.concatenate([returns_pos[idx], returns_neg[idx]])
    sigma = float(np.std(used))
    scale = 1.0 / (top * (sigma if sigma > MIN_RETURN_STD else 1.0))
    return StepWeights(idx, (returns_pos[idx] - returns_neg[idx]) * scale, sigma)


@dataclass(frozen=True)
class ARSStats:
    """What one ARS step did, for the metrics row."""

    chosen: np.ndarray    # the b directions used, best first
    return_std: float     # sigma_R of their 2b returns
    grad_norm: float      # |sum_k w_k delta_k|, before the optimiser
    theta_norm: float     # |theta| after the step


def ars_update(theta: np.ndarray, returns_pos: np.ndarray, returns_neg: np.ndarray,
               offsets: np.ndarray, noise: NoiseTable, optimizer: Optimizer, top: int
               ) -> tuple[np.ndarray, ARSStats]:
    """One ARS step: rank the N antithetic pairs, keep the top b, step theta along them.

    ``returns_pos[k]`` and ``returns_neg[k]`` are the returns of theta +- nu * delta_k, delta_k
    the noise-table window at ``offsets[k]``. The new theta is ``optimizer.step(theta, g)``
    with g = sum over the chosen k of (R+_k - R-_k) / (b * sigma_R) * delta_k; `theta` itself
    is not modified (the optimiser keeps its own moments, Adam's m and v).
    """
    weights = step_weights(returns_pos, returns_neg, top)
    grad = noise.weighted_sum(weights.weights, np.asarray(offsets)[weights.indices], theta.size)
    new_theta = optimizer.step(theta, grad)
    return new_theta, ARSStats(weights.indices, weights.return_std,
                               float(np.linalg.norm(grad)), float(np.linalg.norm(new_theta)))


def split_gradient_cosine(returns_pos: np.ndarray, returns_neg: np.ndarray,
                          offsets: np.ndarray, noise: NoiseTable, dim: int, top: int) -> float:
    """How much of an ARS gradient estimate is signal: the cosine between the estimates of the
    even-numbered and the odd-numbered pairs (each keeping its top half of b), two independent
    estimates of one gradient. Near 0 the step is mostly noise; c > 0 puts the cosine of each
    half's estimate with the true gradient near sqrt(c), and the full estimate's near
    sqrt(2c / (1 + c)) (their average). NaN with fewer than two pairs or a zero estimate."""
    returns_pos = np.asarray(returns_pos, np.float64)
    returns_neg = np.asarray(returns_neg, np.float64)
    offsets = np.asarray(offsets)
    if returns_pos.size < 2:
        return math.nan
    halves = []
    for parity in (0, 1):
        pairs = np.arange(parity, returns_pos.size, 2)
        w = step_weights(returns_pos[pairs], returns_neg[pairs],
                         max(1, min(pairs.size, round(top / 2))))
        halves.append(noise.weighted_sum(w.weights, offsets[pairs][w.indices], dim))
    return cosine(halves[0], halves[1])


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    """cos(a, b); NaN where either is zero."""
    norm = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.dot(a, b) / norm) if norm > 0.0 else math.nan


class Optimizer:
    """Gradient ascent on the flat parameters; `step` returns the new parameters."""

    def step(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        del state


class SGD(Optimizer):
    """theta + alpha * g: the plain step of Mania et al."""

    def __init__(self, step_size: float) -> None:
        self.step_size = step_size

    def step(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        return theta + self.step_size * grad


class Adam(Optimizer):
    """Adam ascent (Kingma and Ba) in float64, an option of Algorithm 1 of PI-ARS."""

    def __init__(self, step_size: float, beta1: float = 0.9, beta2: float = 0.999,
                 eps: float = 1e-8) -> None:
        self.step_size, self.beta1, self.beta2, self.eps = step_size, beta1, beta2, eps
        self.t = 0
        self.m: np.ndarray | None = None
        self.v: np.ndarray | None = None

    def step(self, theta: np.ndarray, grad: np.ndarray) -> np.ndarray:
        if self.m is None or self.v is None:
            self.m, self.v = np.zeros_like(grad), np.zeros_like(grad)
        self.t += 1
        self.m = self.beta1 * self.m + (1 - self.beta1) * grad
        self.v = self.beta2 * self.v + (1 - self.beta2) * grad**2
        m_hat = self.m / (1 - self.beta1**self.t)
        v_hat = self.v / (1 - self.beta2**self.t)
        return theta + self.step_size * m_hat / (np.sqrt(v_hat) + self.eps)

    def state_dict(self) -> dict[str, Any]:
        return {"t": self.t, "m": self.m, "v": self.v}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.t, self.m, self.v = int(state["t"]), state["m"], state["v"]


OPTIMIZERS = ("sgd", "adam")


def make_optimizer(name: str, step_size: float, beta1: float = 0.9, beta2: float = 0.999,
                   eps: float = 1e-8) -> Optimizer:
    if name == "sgd":
        return SGD(step_size)
    if name == "adam":
        return Adam(step_size, beta1, beta2, eps)
    raise ConfigError(f"ars.optimizer={name!r} is unknown (allowed: {', '.join(OPTIMIZERS)})")
