"""mean_stderr: the one mean and standard error of every report."""

import math

import numpy as np
import pytest

from piars.experiment.stats import mean_stderr, mean_stderr_scalar


def test_the_standard_error_is_the_sample_deviation_over_root_n_along_the_runs():
    runs = np.array([[1.0, 2.0, 0.0], [3.0, 2.0, 4.0], [5.0, 2.0, 2.0]])  # 3 runs x 3 points
    mean, se = mean_stderr(runs)
    assert mean == pytest.approx([3.0, 2.0, 2.0])
    assert se == pytest.approx(runs.std(axis=0, ddof=1) / math.sqrt(3))
    assert se[1] == 0.0
    assert mean_stderr(runs.T, axis=1)[1] == pytest.approx(se)


def test_one_value_has_no_spread_and_none_has_no_mean():
    assert mean_stderr_scalar([2.5]) == (2.5, 0.0)
    mean, se = mean_stderr_scalar([])
    assert math.isnan(mean) and math.isnan(se)
    assert mean_stderr(np.ones((1, 4)))[1].tolist() == [0.0] * 4
    assert math.isnan(mean_stderr_scalar([1.0, math.nan])[1])  # NaN is not dropped silently
