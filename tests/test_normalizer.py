"""Running mean/std: per-rollout moments merged in order, flat and dict observations."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from piars.moments import Moments
from piars.normalization import (
    FLAT_KEY,
    NORMALIZER_CLIP,
    NORMALIZER_MIN_STD,
    MomentsCollector,
    ObservationNormalizer,
)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=8), st.integers(0, 1000))
def test_merged_moments_equal_the_moments_of_all_data(sizes, seed):
    rng = np.random.default_rng(seed)
    chunks = [rng.normal(3.0, 2.0, size=(n, 4)) for n in sizes]
    norm = ObservationNormalizer()
    norm.merge({FLAT_KEY: Moments.from_batch(c)} for c in chunks)
    data = np.concatenate(chunks)
    m = norm.moments[FLAT_KEY]
    assert m.count == len(data)
    assert np.allclose(m.mean, data.mean(0))
    if len(data) > 1:
        assert np.allclose(np.sqrt(m.variance()), data.std(0, ddof=1))


def test_merge_order_fixed_gives_identical_bits_whatever_the_grouping():
    rng = np.random.default_rng(0)
    stats = [{FLAT_KEY: Moments.from_batch(rng.normal(size=(50, 3)))} for _ in range(6)]
    a, b = ObservationNormalizer(), ObservationNormalizer()
    a.merge(stats)
    b.merge(stats[:2])
    b.merge(stats[2:])  # same order, two calls (two workers' batches)
    assert np.array_equal(a.moments[FLAT_KEY].mean, b.moments[FLAT_KEY].mean)
    assert np.array_equal(a.moments[FLAT_KEY].m2, b.moments[FLAT_KEY].m2)


def test_dict_observations_are_normalised_per_key():
    rng = np.random.default_rng(1)
    collector = MomentsCollector()
    for _ in range(200):
        collector.add({"proprio": rng.normal(5.0, 2.0, size=3),
                       "depth_front": rng.normal(-1.0, 0.5, size=(2, 4))})
    norm = ObservationNormalizer()
    norm.merge([collector.moments()])
    snap = norm.snapshot()
    assert set(snap.mean) == {"proprio", "depth_front"}
    assert snap.mean["depth_front"].shape == (2, 4)
    out = snap({"proprio": np.full(3, 5.0), "depth_front": np.full((2, 4), -1.0),
                "goal": np.ones(2)})
    assert np.all(np.abs(out["proprio"]) < 0.5) and np.all(np.abs(out["depth_front"]) < 0.5)
    assert np.array_equal(out["goal"], np.ones(2))  # no statistics: passed through


def test_empty_normaliser_is_the_identity_and_a_constant_feature_is_floored_and_clipped():
    norm = ObservationNormalizer()
    x = np.array([1.0, -2.0])
    assert np.array_equal(norm.snapshot()(x), x)
    norm.merge([{FLAT_KEY: Moments.from_batch(np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]]))}])
    snapshot = norm.snapshot()
    assert snapshot.std[FLAT_KEY][0] == NORMALIZER_MIN_STD  # a constant: the floor, not 0
    # A change of 2 in the constant feature is 200 floored stds: cut at the clip.
    assert np.allclose(snapshot(np.array([3.0, 2.0])), [NORMALIZER_CLIP, 0.0])
    assert np.allclose(snapshot(np.array([1.0 + 0.05, 2.0])), [5.0, 0.0])


def test_the_encoder_normalises_by_the_same_rule():
    import torch

    from piars.nets.encoder import ObservationNormalizer as EncoderNormalizer

    batch = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]])
    engine = ObservationNormalizer()
    engine.merge([{"x": Moments.from_batch(batch)}])
    encoder = EncoderNormalizer({"x": (2,)})
    encoder.update({"x": torch.as_tensor(batch)})
    probe = np.array([[1.05, 7.0], [3.0, -40.0]])
    want = np.stack([engine.snapshot()({"x": row})["x"] for row in probe])
    got = encoder.normalize("x", torch.as_tensor(probe)).numpy()
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.abs(got).max() == NORMALIZER_CLIP


def test_a_checkpoint_of_the_legacy_rule_keeps_it():
    norm = ObservationNormalizer()
    norm.merge([{FLAT_KEY: Moments.from_batch(np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]]))}])
    state = norm.state_dict()
    del state["min_std"]  # what checkpoints written before the shared rule hold
    state["clip"] = None
    legacy = ObservationNormalizer()
    legacy.load_state_dict(state)
    # The legacy rule: a std below 1e-8 taken as 1, nothing clipped.
    assert np.allclose(legacy.snapshot()(np.array([3.0, 2.0])), [2.0, 0.0])
    assert legacy.state_dict()["min_std"] is None


def test_clip_and_state_round_trip():
    norm = ObservationNormalizer(clip=1.0)
    norm.merge([{FLAT_KEY: Moments.from_batch(np.random.default_rng(2).normal(size=(30, 2)))}])
    other = ObservationNormalizer()
    other.load_state_dict(norm.state_dict())
    assert np.array_equal(other.snapshot()(np.array([100.0, -100.0])), [1.0, -1.0])
    assert np.array_equal(other.moments[FLAT_KEY].m2, norm.moments[FLAT_KEY].m2)


def test_the_encoder_keeps_the_legacy_rule_by_the_same_function():
    import torch

    from piars.nets.encoder import ObservationNormalizer as EncoderNormalizer
    from piars.normalization import floored_std

    std = np.array([0.0, 5e-9, 1e-3, 2.0])
    assert np.array_equal(floored_std(std, None), [1.0, 1.0, 1e-3, 2.0])
    assert np.array_equal(floored_std(std, NORMALIZER_MIN_STD), [1e-2, 1e-2, 1e-2, 2.0])
    batch = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]])
    engine = ObservationNormalizer(clip=None, min_std=None)
    engine.merge([{"x": Moments.from_batch(batch)}])
    encoder = EncoderNormalizer({"x": (2,)}, clip=None, min_std=None)
    encoder.update({"x": torch.as_tensor(batch)})
    np.testing.assert_array_equal(encoder.std("x").numpy(), engine.snapshot().std["x"])
    assert np.array_equal(encoder.std("x").numpy(), [1.0, 2.0])
