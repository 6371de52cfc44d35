"""ARS ranking and update (V1, V1-t, V2, V2-t), optimisers, the policy view, trainer hooks."""

import numpy as np
import pytest
import torch
from torch import nn

from piars.algos.ars import (
    Adam,
    make_optimizer,
    resolve_top_directions,
    select_top,
    step_weights,
    uses_normalization,
)
from piars.algos.ars_trainer import ARSTrainer
from piars.config import load_config
from piars.errors import ConfigError
from piars.runtime.noise import NoiseTable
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


class RecordingTrainer(ARSTrainer):
    """A PI-ARS-like subclass: keeps trajectories and checkpoints a counter."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.replay = []
        self.hook_calls = 0

    def after_rollouts(self, iteration, results):
        self.hook_calls += 1
        self.replay.extend(r.trajectory for r in results if r.trajectory is not None)
        return {"replay_size": float(len(self.replay))}

    def extra_state(self):
        return {"hook_calls": self.hook_calls}

    def load_extra_state(self, state):
        self.hook_calls = state["hook_calls"]


def test_hooks_and_recorded_trajectories(tmp_path):
    cfg = _small("ars.record_fraction=0.5", "backend.name=serial", "train.max_iterations=2")
    with RecordingTrainer(cfg, tmp_path / "run") as tr:
        tr.train()
        assert tr.hook_calls == 2
        assert 0 < len(tr.replay) < 16  # about half of 2 x 8 rollouts
        t = tr.replay[0]
        n = len(t.actions)
        assert t.observations.shape == (n + 1, 17) and t.actions.shape == (n, 6)
        assert t.rewards.shape == (n,) and t.terminated.dtype == bool
        # which rollouts are recorded is a seeded rule: a second trainer records the same ones
        _, specs = tr.training_specs(1)
    with RecordingTrainer(cfg) as again:
        _, specs2 = again.training_specs(1)
    assert [s.record for s in specs] == [s.record for s in specs2]
    assert any(s.record for s in specs) and not all(s.record for s in specs)
    # both signs of a direction share the environment seed; directions do not
    assert specs[0].env_seed == specs[1].env_seed != specs[2].env_seed
    assert "replay_size" in (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0]


def test_v1_and_v2_differ_only_by_normalisation():
    with ARSTrainer(_small("ars.variant=V1", "ars.top_directions=null",
                           "backend.name=serial")) as v1:
        v1.step()
        assert v1.normalizer.count == 0
    with ARSTrainer(_small("ars.variant=V2", "ars.top_directions=null",
                           "backend.name=serial")) as v2:
        v2.step()
        assert v2.normalizer.count == 8 * 20  # every observation fed to the policy


def test_evaluation_at_start_logs_the_initial_policy_and_changes_no_parameter(tmp_path):
    import csv

    runs = {}
    for at_start in (True, False):
        cfg = _small("backend.name=serial", "train.max_iterations=2", "eval.every=1",
                     f"eval.at_start={str(at_start).lower()}")
        with ARSTrainer(cfg, tmp_path / f"run-{at_start}") as trainer:
            initial = trainer.evaluate(0)[0]
            trainer.train()
            runs[at_start] = trainer.theta.copy()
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
    def eval_seeds(trainer, iteration):
        return [s.env_seed for s in trainer.evaluation_specs(iteration)]

    with ARSTrainer(_small("eval.episodes=3", "eval.fixed_episodes=true")) as fixed:
        assert eval_seeds(fixed, 2) == eval_seeds(fixed, 7)
        assert len(set(eval_seeds(fixed, 2))) == 3
    with ARSTrainer(_small("eval.episodes=3")) as redrawn:
        assert not set(eval_seeds(redrawn, 2)) & set(eval_seeds(redrawn, 7))
