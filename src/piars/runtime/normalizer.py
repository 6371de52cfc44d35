"""Running mean and standard deviation of observations (ARS V2, paper A.4).

Observations are a flat array or a dict of arrays (Gymnasium Box or Dict spaces); statistics
are kept per key. Within an iteration the workers normalise with a frozen snapshot and collect
the moments of what they saw, one set per rollout; the learner merges the sets at the end of the
iteration in the order of the rollouts, so the result does not depend on the worker count.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from piars.moments import NORMALIZER_CLIP, NORMALIZER_MIN_STD, Moments, floored_std

Observation = np.ndarray | Mapping[str, np.ndarray]

# The key under which a flat (non-dict) observation is stored.
FLAT_KEY = ""


def _items(obs: Observation) -> Iterable[tuple[str, np.ndarray]]:
    if isinstance(obs, Mapping):
        return sorted(obs.items())
    return ((FLAT_KEY, obs),)




@dataclass(frozen=True)
class NormalizerSnapshot:
    """Frozen mean and std per key: what the workers normalise with during one iteration."""

    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]
    clip: float | None = None

    def __call__(self, obs: Observation) -> Observation:
        if isinstance(obs, Mapping):
            return {k: self._one(k, v) for k, v in obs.items()}
        return self._one(FLAT_KEY, obs)

    def _one(self, key: str, value: np.ndarray) -> np.ndarray:
        mean = self.mean.get(key)
        if mean is None:  # keys without statistics pass through
            return value
        out = (np.asarray(value, np.float64) - mean) / self.std[key]
        if self.clip is not None:
            out = np.clip(out, -self.clip, self.clip)
        return out


class MomentsCollector:
    """Collects the observations of one rollout and turns them into per-key moments."""

    def __init__(self) -> None:
        self._rows: dict[str, list[np.ndarray]] = {}

    def add(self, obs: Observation) -> None:
        for key, value in _items(obs):
            self._rows.setdefault(key, []).append(np.asarray(value))

    def moments(self) -> dict[str, Moments]:
        return {k: Moments.from_batch(np.stack(rows)) for k, rows in self._rows.items()}


class ObservationNormalizer:
    """Running statistics on the learner; per key for dict observations. Normalises by the one
    rule (`piars.moments.floored_std`, then ``clip``); ``min_std`` None is the legacy rule of
    old checkpoints (`piars.moments.LEGACY_TINY_STD`).

    The network's buffer normaliser (`piars.nets.encoder.ObservationNormalizer`) divides by the
    same `floored_std`; it stays a class of its own because this one lives on the learner in
    numpy: its keys come from the rollouts (a flat observation's key is "", which a module's
    buffers cannot be named), workers merge into it by moments and normalise numpy
    observations with its frozen snapshot, and checkpoints hold it in their own format.
    """

    def __init__(self, clip: float | None = NORMALIZER_CLIP,
                 min_std: float | None = NORMALIZER_MIN_STD) -> None:
        self.clip = clip
        self.min_std = min_std
        self.moments: dict[str, Moments] = {}

    def snapshot(self) -> NormalizerSnapshot:
        mean = {k: m.mean.copy() for k, m in self.moments.items()}
        std = {k: floored_std(np.sqrt(m.variance()), self.min_std)
               for k, m in self.moments.items()}
        return NormalizerSnapshot(mean, std, self.clip)

    def merge(self, per_rollout: Iterable[Mapping[str, Moments]]) -> None:
        """Merge rollout statistics in the given order (the order of the rollouts)."""
        for stats in per_rollout:
            for key in sorted(stats):
                if key not in self.moments:
                    self.moments[key] = Moments.empty(stats[key].mean.shape)
                self.moments[key].merge(stats[key])

    @property
    def count(self) -> int:
        return max((m.count for m in self.moments.values()), default=0)

    def state_dict(self) -> dict[str, Any]:
        return {"clip": self.clip, "min_std": self.min_std,
                "moments": {k: m.state() for k, m in self.moments.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.clip = state["clip"]
        self.min_std = state.get("min_std")  # absent: a checkpoint of the legacy rule
        self.moments = {k: Moments.from_state(m) for k, m in state["moments"].items()}
