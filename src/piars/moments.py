"""Running count, mean and variance that merge exactly (Chan et al.'s parallel formula).

The one implementation behind every running statistic in piars: the observation normaliser
(`piars.normalization`, of the ARS engine and of the networks that normalise their own input)
and the reward normalisation of the PI losses (`piars.algos.pi`). One variance convention for
all: the sample variance, m2 / (n - 1), as reference ARS (Mania et al., 2018) uses; below two
samples the variance is 1, so a single sample neither divides by zero nor blows a feature up.
Merging in a fixed order gives the same figures however the samples were split.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Moments:
    """Count, mean and sum of squared deviations (float64) of samples of one shape."""

    count: int
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, shape: tuple[int, ...]) -> Moments:
        return cls(0, np.zeros(shape, np.float64), np.zeros(shape, np.float64))

    @classmethod
    def from_batch(cls, batch: np.ndarray) -> Moments:
        """The moments of `batch`, samples along the leading axis."""
        x = np.asarray(batch, dtype=np.float64)
        mean = x.mean(axis=0)
        return cls(int(x.shape[0]), mean, ((x - mean) ** 2).sum(axis=0))

    def merge(self, other: Moments) -> None:
        if other.count == 0:
            return
        if self.count == 0:
            self.count, self.mean, self.m2 = other.count, other.mean.copy(), other.m2.copy()
            return
        total = self.count + other.count
        delta = other.mean - self.mean
        self.mean = self.mean + delta * (other.count / total)
        self.m2 = self.m2 + other.m2 + delta**2 * (self.count * other.count / total)
        self.count = total

    def update(self, batch: np.ndarray) -> None:
        """Merge the samples of `batch` (leading axis)."""
        if np.shape(batch)[0] > 0:
            self.merge(Moments.from_batch(batch))

    def variance(self) -> np.ndarray:
        """Sample variance m2 / (n - 1); 1 below two samples."""
        if self.count < 2:
            return np.ones_like(self.mean)
        return self.m2 / (self.count - 1)

    def state(self) -> tuple[int, np.ndarray, np.ndarray]:
        return self.count, self.mean.copy(), self.m2.copy()

    @classmethod
    def from_state(cls, state: tuple[int, np.ndarray, np.ndarray]) -> Moments:
        count, mean, m2 = state
        return cls(int(count), np.array(mean, np.float64), np.array(m2, np.float64))
