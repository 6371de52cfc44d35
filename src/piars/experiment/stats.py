"""Mean and standard error across runs or episodes: the one rule every report uses.

The standard error is the sample standard deviation (ddof 1) over sqrt(n). One value has no
spread to measure: its standard error is 0 (a plot draws no band, a table shows +- 0); no
value at all gives NaN for both.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def mean_stderr(values: ArrayLike, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(mean, standard error) along `axis` (the runs or episodes); NaNs propagate."""
    values = np.asarray(values, dtype=float)
    n = values.shape[axis]
    if n == 0:
        shape = np.delete(np.array(values.shape), axis)
        return np.full(shape, math.nan), np.full(shape, math.nan)
    mean = values.mean(axis=axis)
    se = values.std(axis=axis, ddof=1) / math.sqrt(n) if n > 1 else np.zeros_like(mean)
    return mean, se


def mean_stderr_scalar(values: ArrayLike) -> tuple[float, float]:
    """`mean_stderr` of a 1-d sequence, as two floats."""
    mean, se = mean_stderr(np.asarray(values, dtype=float).reshape(-1))
    return float(mean), float(se)
