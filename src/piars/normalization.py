"""The observation normaliser of piars: running mean and std per key, one min-std rule.

One class, `ObservationNormalizer`, keeps the statistics of every normalised observation in
piars: those of the ARS engine (ARS V2, paper A.4; `piars.algos.search`) and those of a
network that normalises its own input (`piars.nets.encoder`, SAC and PI-SAC). It holds

- the running moments (`piars.moments.Moments`) of each observation key: a dict observation
  (a Gymnasium Dict space) has one set per key, a flat one the key `FLAT_KEY` ("");
- the one rule, x -> clip((x - mean) / floored_std(std, min_std), +-clip), that every
  normalised observation goes through, in `normalize`;
- two ways in, both in a fixed order so that the figures do not depend on how the samples were
  split: `merge` takes the moments of rollouts in rollout order (each ARS rollout collects its
  own with `MomentsCollector`, so the result does not depend on the worker count), `update` a
  batch of observations;
- a frozen `NormalizerSnapshot` (mean and floored std per key, the clip) that the workers
  normalise with during an iteration while the learner's statistics move on;
- its checkpoint state (`state_dict`), which an ARS checkpoint holds under "normalizer".

A network that normalises its own input needs its statistics in its ``state_dict()``:
`piars.nets.encoder.NormalizerBuffers` holds this class's count, mean and m2 as module buffers,
builds an `ObservationNormalizer` from them to update or to normalise, and has no statistics of
its own. `normalize` is the one formula for numpy arrays (the workers, in float64) and torch
tensors (the network, in its dtype, and the TorchScript export) alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from piars.moments import Moments

Observation = np.ndarray | Mapping[str, np.ndarray]

# The key under which a flat (non-dict) observation is stored.
FLAT_KEY = ""

# The rule of every observation normaliser: x -> clip((x - mean) / max(std, MIN_STD), +-CLIP).
# The floor keeps a feature that barely varied in the statistics (a depth pixel that always
# saw the same stone top, a contact flag that never changed) from being multiplied by up to
# 1/std when it does change: 1 cm, 0.01 rad or 0.01 of an action unit is below any change
# that matters to the policy. The clip bounds what is left; `benchmarks/normalizer_range.py`
# measures how often it binds (docs/NETWORKS.md).
NORMALIZER_MIN_STD = 1e-2
NORMALIZER_CLIP = 10.0

# The rule of checkpoints written before NORMALIZER_MIN_STD (their normaliser state has no
# "min_std"): a std below this was taken as 1, any other used as it was, nothing clipped. Such
# policies keep the rule they were trained with (the policy shipped from the first campaign).
LEGACY_TINY_STD = 1e-8


def floored_std(std: np.ndarray, min_std: float | None) -> np.ndarray:
    """The one min-std rule: ``max(std, min_std)``; with ``min_std`` None the legacy rule (a
    std below `LEGACY_TINY_STD` taken as 1)."""
    if min_std is None:
        return np.where(std < LEGACY_TINY_STD, 1.0, std)
    return np.maximum(std, min_std)


# value, mean and std unannotated: a numpy array or a torch tensor (TorchScript, which compiles
# this for the exported policy, reads an unannotated argument as a tensor)
def normalize(value, mean, std, clip: float | None):
    """(value - mean) / std, cut to [-clip, clip] (nothing cut when clip is None): the one
    normalising formula, for numpy arrays and torch tensors alike (both have ``-``, ``/`` and
    ``.clip``); the caller gives all three in the dtype to compute in."""
    out = (value - mean) / std
    if clip is not None:
        out = out.clip(-clip, clip)
    return out


def _items(obs: Observation) -> Iterable[tuple[str, np.ndarray]]:
    if isinstance(obs, Mapping):
        return sorted(obs.items())
    return ((FLAT_KEY, obs),)


@dataclass(frozen=True)
class NormalizerSnapshot:
    """Frozen mean and floored std per key, and the clip: what the workers normalise with
    during one iteration (in float64; keys without statistics pass through)."""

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
        return normalize(np.asarray(value, np.float64), mean, self.std[key], self.clip)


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
    """Running moments per observation key and the one rule to normalise by them.

    ``clip`` None: nothing clipped; ``min_std`` None: the legacy rule of old checkpoints
    (`floored_std`). Before a key has statistics it passes through a snapshot unchanged; a
    key whose moments are empty (a network's buffers before the first update) has mean 0 and
    std 1.
    """

    def __init__(self, clip: float | None = NORMALIZER_CLIP,
                 min_std: float | None = NORMALIZER_MIN_STD,
                 moments: Mapping[str, Moments] | None = None) -> None:
        self.clip = clip
        self.min_std = min_std
        self.moments: dict[str, Moments] = dict(moments or {})

    @property
    def count(self) -> int:
        return max((m.count for m in self.moments.values()), default=0)

    def std(self, key: str) -> np.ndarray:
        """The std `key` is divided by: the sample std, floored by the one rule."""
        return floored_std(np.sqrt(self.moments[key].variance()), self.min_std)

    def snapshot(self) -> NormalizerSnapshot:
        mean = {k: m.mean.copy() for k, m in self.moments.items()}
        std = {k: self.std(k) for k in self.moments}
        return NormalizerSnapshot(mean, std, self.clip)

    def merge(self, per_rollout: Iterable[Mapping[str, Moments]]) -> None:
        """Merge rollout statistics in the given order (the order of the rollouts)."""
        for stats in per_rollout:
            for key in sorted(stats):
                if key not in self.moments:
                    self.moments[key] = Moments.empty(stats[key].mean.shape)
                self.moments[key].merge(stats[key])

    def update(self, batch: Mapping[str, np.ndarray]) -> None:
        """Merge a batch of observations per key (samples along the leading axis)."""
        self.merge([{key: Moments.from_batch(rows) for key, rows in batch.items()
                     if np.shape(rows)[0] > 0}])

    def state_dict(self) -> dict[str, Any]:
        return {"clip": self.clip, "min_std": self.min_std,
                "moments": {k: m.state() for k, m in self.moments.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.clip = state["clip"]
        self.min_std = state.get("min_std")  # absent: a checkpoint of the legacy rule
        self.moments = {k: Moments.from_state(m) for k, m in state["moments"].items()}
