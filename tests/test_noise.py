"""The shared noise table and the derived seed streams."""

import numpy as np
import pytest

from piars.errors import ConfigError
from piars.runtime.noise import (
    STREAM_DIRECTIONS,
    STREAM_ENV,
    NoiseTable,
    derive_seed,
    shared_noise_table,
    stream_rng,
)


def test_table_is_a_function_of_its_seed():
    a, b, c = NoiseTable(10_000, 3), NoiseTable(10_000, 3), NoiseTable(10_000, 4)
    assert a.noise.dtype == np.float32
    assert np.array_equal(a.noise, b.noise)
    assert not np.array_equal(a.noise, c.noise)
    assert abs(float(a.noise.mean())) < 0.05 and abs(float(a.noise.std()) - 1) < 0.05


def test_table_is_read_only_and_cached_per_process():
    t = shared_noise_table(5_000, 11)
    assert shared_noise_table(5_000, 11) is t
    with pytest.raises(ValueError):
        t.noise[0] = 1.0


def test_offsets_stay_inside_the_table():
    t = NoiseTable(1_000, 0)
    offsets = t.sample_offsets(np.random.default_rng(0), 990, 500)
    assert offsets.min() >= 0 and offsets.max() <= 10
    assert t.get(int(offsets[0]), 990).shape == (990,)


def test_too_many_parameters_for_the_table_is_a_config_error():
    with pytest.raises(ConfigError, match="noise_table_size"):
        NoiseTable(100, 0).sample_offsets(np.random.default_rng(0), 101, 1)


def test_weighted_sum_matches_the_dense_sum_in_any_batching():
    t = NoiseTable(50_000, 1)
    rng = np.random.default_rng(2)
    offsets = t.sample_offsets(rng, 300, 70)
    weights = rng.standard_normal(70)
    dense = sum(w * t.get(int(o), 300).astype(np.float64) for w, o in zip(weights, offsets,
                                                                          strict=True))
    assert np.allclose(t.weighted_sum(weights, offsets, 300, batch=8), dense, rtol=1e-12)
    assert np.allclose(t.weighted_sum(weights, offsets, 300, batch=64), dense, rtol=1e-12)


def test_derived_seeds_depend_on_every_key_and_not_on_call_order():
    s = derive_seed(237, STREAM_ENV, 5, 3)
    assert s == derive_seed(237, STREAM_ENV, 5, 3)
    others = {derive_seed(237, STREAM_ENV, 5, 4), derive_seed(237, STREAM_ENV, 6, 3),
              derive_seed(238, STREAM_ENV, 5, 3), derive_seed(237, STREAM_DIRECTIONS, 5, 3)}
    assert s not in others and len(others) == 4
    a = stream_rng(1, STREAM_DIRECTIONS, 9).integers(0, 1 << 30, 4)
    stream_rng(1, STREAM_DIRECTIONS, 8).integers(0, 1 << 30, 100)  # another draw between
    assert np.array_equal(a, stream_rng(1, STREAM_DIRECTIONS, 9).integers(0, 1 << 30, 4))
