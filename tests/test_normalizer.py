"""The one observation normaliser (piars.normalization): per-rollout moments merged in order,
flat and dict observations, one min-std rule, and the network's buffers that hold it."""

from pathlib import Path

import numpy as np
import pytest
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

    from piars.nets.encoder import NormalizerBuffers

    batch = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]])
    engine = ObservationNormalizer()
    engine.merge([{"x": Moments.from_batch(batch)}])
    encoder = NormalizerBuffers({"x": (2,)})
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

    from piars.nets.encoder import NormalizerBuffers
    from piars.normalization import floored_std

    std = np.array([0.0, 5e-9, 1e-3, 2.0])
    assert np.array_equal(floored_std(std, None), [1.0, 1.0, 1e-3, 2.0])
    assert np.array_equal(floored_std(std, NORMALIZER_MIN_STD), [1e-2, 1e-2, 1e-2, 2.0])
    batch = np.array([[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]])
    engine = ObservationNormalizer(clip=None, min_std=None)
    engine.merge([{"x": Moments.from_batch(batch)}])
    encoder = NormalizerBuffers({"x": (2,)}, clip=None, min_std=None)
    encoder.update({"x": torch.as_tensor(batch)})
    np.testing.assert_array_equal(encoder.std("x").numpy(), engine.snapshot().std["x"])
    assert np.array_equal(encoder.std("x").numpy(), [1.0, 2.0])


# Network states written before the network's normaliser held only count, mean and m2 (its
# buffers had a var per key too), and what that code computed
# (tests/data/make_old_normalizer_states.py).
OLD_STATES = Path(__file__).with_name("data") / "old_normalizer_states.pt"


def test_a_network_state_of_the_earlier_format_loads_and_normalises_as_before():
    import torch

    from piars.nets.encoder import Encoder

    old = torch.load(OLD_STATES, weights_only=True)
    assert any(name.endswith(".var") for name in old["state"])  # the earlier format
    encoder = Encoder({}, proprio_dim=3, latent_dim=4)
    encoder.load_state_dict(old["state"])  # strict: the var buffers are converted away
    assert set(encoder.state_dict()) == {n for n in old["state"] if not n.endswith(".var")}
    with torch.no_grad():
        assert torch.equal(encoder.normalizer.normalize("proprio", old["probe"]),
                           old["normalised"])
        assert torch.equal(encoder({"proprio": old["probe"]}), old["encoded"])
    encoder.normalizer.update({"proprio": old["more"]})  # and the statistics go on the same
    for name, value in encoder.state_dict().items():
        assert torch.equal(value, old["after"][name]), name


def test_the_one_conversion_of_earlier_network_states():
    import torch

    from piars.errors import CheckpointError
    from piars.nets.encoder import Encoder, upgrade_network_state
    from piars.runtime.policies import load_policy_state

    old = torch.load(OLD_STATES, weights_only=True)
    encoder = Encoder({}, proprio_dim=3, latent_dim=4)
    # a policy_state (numpy, as in ARS checkpoints) converts by the same function
    numpy_state = {name: value.numpy() for name, value in old["state"].items()}
    upgraded = upgrade_network_state(encoder, numpy_state)
    assert set(upgraded) == set(encoder.state_dict())
    assert set(numpy_state) > set(upgraded)  # the input is left as it was
    load_policy_state(encoder, numpy_state)
    assert torch.equal(encoder.normalizer.stats["proprio"].m2,
                       old["state"]["normalizer.stats.proprio.m2"])
    # a var set from outside (count 1, m2 0, var 4) has no count and m2 to divide the same
    with pytest.raises(CheckpointError, match=r"normalizer\.stats\.proprio\.var"):
        Encoder({}, proprio_dim=3, latent_dim=4).load_state_dict(old["absorbed"])


def test_a_network_holds_the_normaliser_state_in_buffers_updated_in_place():
    import torch

    from piars.nets.encoder import NormalizerBuffers

    rng = np.random.default_rng(4)
    buffers = NormalizerBuffers({"x": (2, 3), "y": (1,)}, clip=3.0, min_std=0.5)
    assert sorted(name for name, _ in buffers.named_buffers()) == [
        f"stats.{k}.{b}" for k in ("x", "y") for b in ("count", "m2", "mean")]
    before = list(buffers.buffers())
    batch = {"x": rng.normal(size=(7, 2, 3)), "y": rng.normal(size=(7, 1))}
    buffers.update(batch)
    # in place: SAC's target encoder copies the online one's buffers by reference
    assert all(a is b for a, b in zip(before, buffers.buffers(), strict=True))
    engine = ObservationNormalizer(clip=3.0, min_std=0.5)
    engine.update(batch)
    ours = buffers.normalizer()
    assert (ours.clip, ours.min_std) == (3.0, 0.5)
    for key in batch:
        assert ours.moments[key].count == engine.moments[key].count == 7
        assert np.array_equal(ours.moments[key].m2, engine.moments[key].m2)
        assert np.array_equal(buffers.std(key).numpy(), engine.std(key))
    probe = rng.normal(size=(4, 2, 3)) * 5
    assert np.array_equal(buffers.normalize("x", torch.as_tensor(probe)).numpy(),
                          engine.snapshot()({"x": probe})["x"])  # float64: the same bits
    other = NormalizerBuffers({"x": (2, 3), "y": (1,)})
    other.load(engine)
    for a, b in zip(other.buffers(), buffers.buffers(), strict=True):
        assert torch.equal(a, b)


def test_one_formula_for_numpy_and_torch_and_torchscript():
    import torch

    from piars.normalization import normalize

    rng = np.random.default_rng(5)
    value, mean = rng.normal(0, 30, (6, 4)), rng.normal(size=4)
    std = rng.uniform(0.01, 2.0, 4)
    want = np.clip((value - mean) / std, -10.0, 10.0)
    assert np.array_equal(normalize(value, mean, std, 10.0), want)
    tensors = [torch.as_tensor(a) for a in (value, mean, std)]
    assert np.array_equal(normalize(*tensors, 10.0).numpy(), want)
    scripted = torch.jit.script(normalize)
    assert np.array_equal(scripted(*tensors, 10.0).numpy(), want)
    assert np.array_equal(scripted(*tensors, None).numpy(), (value - mean) / std)
