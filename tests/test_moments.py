"""One running-moments implementation and one variance convention (m2 / (n - 1)) behind the
observation normaliser (the ARS engine's and the one a network holds in its buffers) and the PI
reward normalisation."""

import numpy as np
import pytest
import torch

from piars.algos.pi import RewardMoments
from piars.moments import Moments
from piars.nets.encoder import NormalizerBuffers as EncoderNormalizer
from piars.normalization import FLAT_KEY
from piars.normalization import ObservationNormalizer as ARSNormalizer


def _batches(rng: np.random.Generator) -> list[np.ndarray]:
    return [rng.normal(2.0, 3.0, size=(n, 4)) for n in (1, 5, 17, 2)]


def test_moments_merge_in_any_split_equals_one_batch():
    rng = np.random.default_rng(0)
    batches = _batches(rng)
    merged = Moments.empty((4,))
    for batch in batches:
        merged.update(batch)
    whole = np.concatenate(batches)
    np.testing.assert_allclose(merged.mean, whole.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(merged.variance(), whole.var(axis=0, ddof=1), rtol=1e-12)
    assert merged.count == len(whole)


def test_variance_is_one_below_two_samples():
    one = Moments.from_batch(np.array([[3.0, -1.0]]))
    np.testing.assert_array_equal(one.variance(), [1.0, 1.0])
    np.testing.assert_array_equal(Moments.empty((2,)).variance(), [1.0, 1.0])


def test_the_three_normalisers_agree_on_the_standard_deviation():
    rng = np.random.default_rng(1)
    batches = _batches(rng)
    expected = np.concatenate(batches).std(axis=0, ddof=1)

    ars = ARSNormalizer()
    ars.merge({FLAT_KEY: Moments.from_batch(b)} for b in batches)
    np.testing.assert_allclose(ars.snapshot().std[FLAT_KEY], expected, rtol=1e-12)

    encoder = EncoderNormalizer({"proprio": (4,)}, clip=None, min_std=1e-12)
    for batch in batches:
        encoder.update({"proprio": torch.as_tensor(batch)})
    np.testing.assert_allclose(encoder.std("proprio").numpy(), expected, rtol=1e-12)

    rewards = RewardMoments()
    for batch in batches:
        rewards.update(batch[:, 0])
    assert rewards.std == pytest.approx(expected[0], rel=1e-12)


def test_encoder_statistics_survive_a_state_dict_round_trip():
    rng = np.random.default_rng(2)
    first = EncoderNormalizer({"proprio": (4,)}, clip=None)
    for batch in _batches(rng):
        first.update({"proprio": batch})
    second = EncoderNormalizer({"proprio": (4,)}, clip=None)
    second.load_state_dict(first.state_dict())
    extra = rng.normal(size=(6, 4))
    first.update({"proprio": extra})
    second.update({"proprio": extra})
    torch.testing.assert_close(first.std("proprio"), second.std("proprio"), rtol=0, atol=0)
