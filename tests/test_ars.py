"""ARS ranking and update (V1, V1-t, V2, V2-t), optimisers, the policy view, the ARS object
under the Runner, and a custom algorithm plugged into the Runner."""

import numpy as np
import pytest
import torch
from torch import nn

from piars.algorithm_registry import register_algorithm, unregister_algorithm
from piars.algos.ars import (
    Adam,
    ars_update,
    make_optimizer,
    select_top,
    step_weights,
    uses_normalization,
)
from piars.algos.ars_algorithm import make_ars
from piars.algos.interface import ARS_CURVE_LABELS, IterationResult
from piars.config import load_config, resolve_top_directions
from piars.errors import ConfigError
from piars.experiment.runner import Runner
from piars.runtime.noise import NoiseTable, shared_noise_table
from piars.runtime.policies import FlatParameters, LinearPolicy


def test_top_directions_rank_by_the_better_of_both_signs():
    pos = np.array([1.0, 5.0, 2.0, 0.0])
    neg = np.array([4.0, 0.0, 2.0, 6.0])
    assert list(select_top(pos, neg, 2)) == [3, 1]
    assert list(select_top(np.zeros(3), np.zeros(3), 3)) == [0, 1, 2]  # ties: direction order


def test_step_weights_follow_the_paper_formula():
    pos = np.array([3.0, 1.0, 7.0, 2.0])
    neg = np.array([1.0, 2.0, 4.0, 5.0])
    w = step_weights(pos, neg, 2)
    assert list(w.indices) == [2, 3]
    sigma = np.std([7.0, 2.0, 4.0, 5.0])
    assert w.return_std == pytest.approx(sigma)
    assert np.allclose(w.weights, np.array([7 - 4, 2 - 5]) / (2 * sigma))


def test_ars_update_is_the_paper_step_and_leaves_its_inputs_alone():
    table = NoiseTable(1000, 3)
    dim = 5
    theta = np.linspace(-1.0, 1.0, dim)
    before = theta.copy()
    offsets = np.array([0, 10, 20, 30])
    pos = np.array([3.0, 1.0, 7.0, 2.0])
    neg = np.array([1.0, 2.0, 4.0, 5.0])
    new, stats = ars_update(theta, pos, neg, offsets, table, make_optimizer("sgd", 0.1), top=2)
    sigma = np.std([7.0, 2.0, 4.0, 5.0])
    grad = ((7 - 4) * table.get(20, dim).astype(np.float64)
            + (2 - 5) * table.get(30, dim).astype(np.float64)) / (2 * sigma)
    np.testing.assert_allclose(new, before + 0.1 * grad, rtol=1e-12)
    assert np.array_equal(theta, before)
    assert list(stats.chosen) == [2, 3] and stats.return_std == pytest.approx(sigma)
    assert stats.grad_norm == pytest.approx(np.linalg.norm(grad))
    assert stats.theta_norm == pytest.approx(np.linalg.norm(new))


def test_equal_returns_do_not_divide_by_zero():
    w = step_weights(np.ones(3), np.ones(3), 3)
    assert np.all(np.isfinite(w.weights)) and np.all(w.weights == 0)


def test_variants_and_top_b_are_checked():
    assert resolve_top_directions("V1", 8, None) == 8
    assert resolve_top_directions("V2-t", 32, 4) == 4
    assert uses_normalization("V2-t") and uses_normalization("V2")
    assert not uses_normalization("V1") and not uses_normalization("V1-t")
    with pytest.raises(ConfigError, match="top_directions=40"):
        resolve_top_directions("V2-t", 32, 40)
    with pytest.raises(ConfigError, match="V1-t, V2-t"):
        resolve_top_directions("V2", 32, 4)
    with pytest.raises(ConfigError, match="allowed: V1, V1-t, V2, V2-t"):
        resolve_top_directions("V3", 32, 4)
    with pytest.raises(ConfigError, match="allowed: sgd, adam"):
        make_optimizer("rmsprop", 0.1)


@pytest.mark.parametrize(("optimizer", "top"), [("sgd", 4), ("sgd", 16), ("adam", 4)])
def test_ars_climbs_a_concave_objective(optimizer, top):
    # R(theta) = -|theta - target|^2; ARS with the real noise table must approach the target.
    rng = np.random.default_rng(0)
    dim, n, nu = 20, 16, 0.05
    table = NoiseTable(20_000, 5)
    target = rng.normal(size=dim)
    theta = np.zeros(dim)
    opt = make_optimizer(optimizer, 0.05)

    def reward(x):
        return -float(np.sum((x - target) ** 2))

    start = reward(theta)
    for _ in range(150):
        offsets = table.sample_offsets(rng, dim, n)
        deltas = [table.get(int(o), dim).astype(np.float64) for o in offsets]
        pos = np.array([reward(theta + nu * d) for d in deltas])
        neg = np.array([reward(theta - nu * d) for d in deltas])
        w = step_weights(pos, neg, top)
        theta = opt.step(theta, table.weighted_sum(w.weights, offsets[w.indices], dim))
    assert reward(theta) > 0.05 * start  # at least 95% of the way


def test_adam_state_round_trips():
    a, b = Adam(0.1), Adam(0.1)
    g = np.array([1.0, -2.0])
    x = a.step(np.zeros(2), g)
    b.load_state_dict(a.state_dict())
    assert np.array_equal(a.step(x, g), b.step(x, g))


class TwoPart(nn.Module):
    def __init__(self):
        super().__init__()
        self.encoder = nn.Linear(3, 2)
        self.head = nn.Linear(2, 1, bias=False)


def test_flat_parameters_search_only_the_named_subset():
    m = TwoPart()
    before = m.encoder.weight.detach().clone()
    flat = FlatParameters(m, ["head."])
    assert flat.names == ["head.weight"] and flat.size == 2
    flat.set(np.array([0.5, -1.5]))
    assert torch.equal(m.head.weight, torch.tensor([[0.5, -1.5]]))
    assert torch.equal(m.encoder.weight, before)
    assert np.array_equal(flat.get(), [0.5, -1.5])
    assert FlatParameters(m).size == 3 * 2 + 2 + 2
    with pytest.raises(ConfigError, match="matches no parameter"):
        FlatParameters(m, ["decoder."])


def test_linear_policy_fast_path_matches_forward():
    p = LinearPolicy(3, 2)
    FlatParameters(p).set(np.arange(6.0))
    x = np.array([1.0, -1.0, 2.0])
    assert np.allclose(p.act(x), p(torch.as_tensor(x)).detach().numpy())
    assert np.allclose(p.act(x), np.arange(6.0).reshape(2, 3) @ x)


def _small(*extra):
    return load_config("halfcheetah_v2t", overrides=[
        "env.max_episode_steps=20", "ars.num_directions=4", "ars.top_directions=2",
        "eval.episodes=1", "ars.noise_table_size=20000", "train.progress=false", *extra])


class _closing:
    """Close an algorithm object at the end of a with-block."""

    def __init__(self, algo):
        self.algo = algo

    def __enter__(self):
        return self.algo

    def __exit__(self, *exc):
        self.algo.close()


def test_recorded_trajectories_follow_a_seeded_rule():
    cfg = _small("ars.record_fraction=0.5", "backend.name=serial")
    with _closing(make_ars(cfg)) as algo:
        _, specs = algo.search.training_specs(1)
        results = algo.search.run(specs)
    recorded = [r.trajectory for r in results if r.trajectory is not None]
    assert 0 < len(recorded) < 8  # about half of 2 x 4 rollouts
    t = recorded[0]
    n = len(t.actions)
    assert t.observations.shape == (n + 1, 17) and t.actions.shape == (n, 6)
    assert t.rewards.shape == (n,) and t.terminated.dtype == bool
    assert [s.record for s in specs] == [r.trajectory is not None for r in results]
    # which rollouts are recorded is a seeded rule: a second search records the same ones
    with _closing(make_ars(cfg)) as again:
        _, specs2 = again.search.training_specs(1)
    assert [s.record for s in specs] == [s.record for s in specs2]
    # both signs of a direction share the environment seed; directions do not
    assert specs[0].env_seed == specs[1].env_seed != specs[2].env_seed


class CountingARS:
    """A custom algorithm: ARS plus a counter in its metrics and its state (composition)."""

    name = label = "counting"
    curve_labels = ARS_CURVE_LABELS

    def __init__(self, config, backend=None):
        self.ars = make_ars(config, backend)
        self.calls = 0

    def episodes_per_iteration(self):
        return self.ars.episodes_per_iteration()

    def collect(self, counters):
        return self.ars.collect(counters)

    def update(self, counters, collected):
        self.calls += 1
        result = self.ars.update(counters, collected)
        return IterationResult(result.episodes, result.env_steps,
                               {**result.metrics, "calls": float(self.calls)}, result.timings)

    def evaluate(self, env_seeds):
        return self.ars.evaluate(env_seeds)

    def state_dict(self):
        return {"ars": self.ars.state_dict(), "calls": self.calls}

    def load_state_dict(self, state):
        self.ars.load_state_dict(state["ars"])
        self.calls = state["calls"]

    def close(self):
        self.ars.close()


def test_a_registered_algorithm_trains_checkpoints_and_resumes_under_the_runner(tmp_path):
    register_algorithm("counting", CountingARS)
    try:
        cfg = _small("algo=counting", "backend.name=serial", "train.max_iterations=3",
                     "train.checkpoint_every=2", "eval.every=2")
        with Runner(cfg) as straight:
            straight.train()
        first_cfg = _small("algo=counting", "backend.name=serial", "train.max_iterations=2",
                           "train.checkpoint_every=2", "eval.every=2")
        with Runner(first_cfg, tmp_path / "run") as first:
            first.train()
        with Runner(cfg, tmp_path / "run") as second:
            assert second.resume() == 2 and second.algorithm.calls == 2
            summary = second.train(resumed=True)
        assert summary.iterations == 3 and second.algorithm.calls == 3
        assert np.array_equal(second.algorithm.ars.theta, straight.algorithm.ars.theta)
        header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
        assert "calls" in header
    finally:
        unregister_algorithm("counting")


def test_v1_and_v2_differ_only_by_normalisation():
    with Runner(_small("ars.variant=V1", "ars.top_directions=null",
                       "backend.name=serial")) as v1:
        v1.iterate()
        assert v1.algorithm.search.normalizer.count == 0
    with Runner(_small("ars.variant=V2", "ars.top_directions=null",
                       "backend.name=serial")) as v2:
        v2.iterate()
        # every observation fed to the policy
        assert v2.algorithm.search.normalizer.count == 8 * 20


def test_evaluation_at_start_logs_the_initial_policy_and_changes_no_parameter(tmp_path):
    import csv

    runs = {}
    for at_start in (True, False):
        cfg = _small("backend.name=serial", "train.max_iterations=2", "eval.every=1",
                     f"eval.at_start={str(at_start).lower()}")
        with Runner(cfg, tmp_path / f"run-{at_start}") as runner:
            initial = runner.evaluate(0).return_mean
            runner.train()
            runs[at_start] = runner.algorithm.theta.copy()
        with open(tmp_path / f"run-{at_start}" / "metrics.csv") as f:
            rows = list(csv.DictReader(f))
        if at_start:
            assert [int(r["iteration"]) for r in rows] == [0, 1, 2]
            assert float(rows[0]["episodes"]) == 0.0
            assert float(rows[0]["eval_return_mean"]) == pytest.approx(initial)
        else:
            assert [int(r["iteration"]) for r in rows] == [1, 2]
    np.testing.assert_array_equal(runs[True], runs[False])


def test_fixed_evaluation_episodes_replay_the_same_seeds():
    with Runner(_small("eval.episodes=3", "eval.fixed_episodes=true")) as fixed:
        assert fixed.evaluation_seeds(2) == fixed.evaluation_seeds(7)
        assert len(set(fixed.evaluation_seeds(2))) == 3
    with Runner(_small("eval.episodes=3")) as redrawn:
        assert not set(redrawn.evaluation_seeds(2)) & set(redrawn.evaluation_seeds(7))


def test_an_evaluation_seed_gives_runs_of_other_seeds_the_same_courses():
    shared = ("eval.episodes=3", "eval.fixed_episodes=true", "eval.seed=1000")
    with Runner(_small("seed=0", *shared)) as a, Runner(_small("seed=1", *shared)) as b:
        assert a.evaluation_seeds(2) == b.evaluation_seeds(5)
    own_courses = shared[:2]
    with Runner(_small("seed=0", *own_courses)) as own, \
            Runner(_small("seed=1", *own_courses)) as other:
        assert not set(own.evaluation_seeds(2)) & set(other.evaluation_seeds(2))


def test_evaluation_episodes_can_run_longer_than_training_episodes():
    # HalfCheetah never terminates early, so an episode lasts exactly its horizon.
    with Runner(_small("eval.episodes=2", "eval.max_episode_steps=33")) as runner:
        row = runner.iterate()
        assert row["env_steps"] == 8 * 20  # 4 antithetic pairs of 20-step training episodes
        assert [e.steps for e in runner.algorithm.evaluate([1, 2])] == [33, 33]
    with Runner(_small("eval.episodes=1")) as runner:
        assert [e.steps for e in runner.algorithm.evaluate([1])] == [20]
    with pytest.raises(ConfigError, match="eval.max_episode_steps"):
        _small("eval.max_episode_steps=0")


def test_split_gradient_cosine_sees_a_gradient_and_not_noise():
    """Returns from a linear objective give two half estimates that agree; returns that are
    noise give halves about orthogonal in a large theta, so the metric tells them apart."""
    from piars.algos.ars import split_gradient_cosine

    n = 128
    noise = shared_noise_table(100_000, 5)
    rng = np.random.default_rng(0)
    # Noiseless returns still give each half's estimate a cosine of about sqrt(64 / (64 +
    # dim)) with the gradient: the metric also says when theta is too large for N directions.
    dim = 16
    gradient = rng.standard_normal(dim)
    offsets = noise.sample_offsets(rng, dim, n)
    deltas = np.stack([noise.get(int(o), dim) for o in offsets])
    signal = split_gradient_cosine(deltas @ gradient, -(deltas @ gradient), offsets, noise,
                                   dim, n)
    assert signal > 0.5
    dim = 400
    offsets = noise.sample_offsets(rng, dim, n)
    noisy = [split_gradient_cosine(rng.standard_normal(n), rng.standard_normal(n), offsets,
                                   noise, dim, n) for _ in range(50)]
    assert abs(np.mean(noisy)) < 0.05 and max(np.abs(noisy)) < 0.3
    assert np.isnan(split_gradient_cosine(np.ones(1), np.zeros(1), offsets[:1], noise, dim, 1))
