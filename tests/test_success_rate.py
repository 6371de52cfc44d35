"""Success rates beside returns: rollouts, training-time evaluations, the comparison tables."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import yaml

from piars.config import load_config
from piars.experiment.campaign import run_statistics, summary_rows
from piars.experiment.compare import aggregate, read_run_curve
from piars.experiment.evaluate import episode_seeds, evaluate_run
from piars.experiment.logger import read_metrics
from piars.experiment.runner import Runner
from piars.runtime.rollout import success_rate

ENV_ID = "piars_test/EvenSeedsSucceed-v0"


class EvenSeedsSucceed(gym.Env):
    """Three steps of nothing; the episode succeeds when its reset seed is even."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._succeeds, self._t = seed is not None and seed % 2 == 0, 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self._t += 1
        done = self._t >= 3
        return (np.zeros(2, np.float32), 1.0, done, False,
                {"success": bool(done and self._succeeds), "distance_travelled_m": 0.5 * self._t})


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=EvenSeedsSucceed)


def _even_share(seeds):
    return float(np.mean([s % 2 == 0 for s in seeds]))


def test_success_rate_ignores_envs_without_a_signal():
    assert success_rate([True, False, True, None]) == pytest.approx(2 / 3)
    assert math.isnan(success_rate([None, None]))


def test_ars_evaluations_log_the_success_rate(tmp_path):
    cfg = load_config(None, overrides=[
        f"env.id={ENV_ID}", "env.max_episode_steps=5", "ars.num_directions=2",
        "ars.noise_table_size=1000", "eval.every=1", "eval.episodes=8", "backend.name=serial",
        "train.max_iterations=2", "train.progress=false"])
    with Runner(cfg, tmp_path) as runner:
        runner.train()
        expected = [_even_share(runner.evaluation_seeds(it)) for it in (1, 2)]
    rows = read_metrics(tmp_path / "metrics.csv")
    assert [r["eval_success_rate"] for r in rows] == pytest.approx(expected)
    assert 0.0 < expected[0] < 1.0  # the seeds are mixed, so the check can fail
    assert [r["eval_distance_mean_m"] for r in rows] == pytest.approx([1.5, 1.5])
    # `piars eval` of the same run folder: the table and eval.json.
    summary = evaluate_run(tmp_path, episodes=6, seed=0)
    rate = _even_share(episode_seeds(0, 6))
    assert summary.success_rate == pytest.approx(rate)
    assert f"success rate       {rate:6.1%}" in summary.table()
    assert json.loads((tmp_path / "eval.json").read_text())["success_rate"] == pytest.approx(rate)
    # An env with no success signal logs an empty column, not a made-up 0.
    cfg = load_config(None, overrides=[
        "env.id=Pendulum-v1", "env.max_episode_steps=5", "ars.num_directions=2",
        "ars.noise_table_size=1000", "eval.every=1", "eval.episodes=2", "backend.name=serial",
        "train.max_iterations=1", "train.progress=false"])
    with Runner(cfg, tmp_path / "pendulum") as runner:
        runner.train()
    assert math.isnan(read_metrics(tmp_path / "pendulum" / "metrics.csv")[0]["eval_success_rate"])


def test_sac_evaluations_report_the_success_rate():
    cfg = load_config(None, overrides=[
        "algo=sac", f"env.id={ENV_ID}", "env.max_episode_steps=5", "sac.encoder=identity",
        "sac.actor_hidden=[8]", "sac.critic_hidden=[8]",
        "policy.kwargs.normalize_observations=false", "eval.episodes=8",
        "train.progress=false"])
    with Runner(cfg) as runner:
        stats = runner.evaluate(3)
        seeds = runner.evaluation_seeds(3)
    assert stats.return_mean == pytest.approx(3.0) and stats.steps == 24
    assert stats.success_rate == pytest.approx(_even_share(seeds))


def _fake_run(path, algo, episodes, returns, successes=None):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump({"algo": algo, "env": {"id": "X"}}))
    header = "iteration,episodes,eval_return_mean" + (",eval_success_rate" if successes else "")
    lines = [header]
    for i, (e, r) in enumerate(zip(episodes, returns, strict=True)):
        lines.append(f"{i},{e},{r}" + (f",{successes[i]}" if successes else ""))
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    return path


def test_comparison_reports_the_success_rate_per_group(tmp_path):
    runs = [_fake_run(tmp_path / "a0", "piars", [0, 100], [0.0, 2.0], [0.0, 0.5]),
            _fake_run(tmp_path / "a1", "piars", [0, 100], [0.0, 4.0], [0.0, 1.0]),
            _fake_run(tmp_path / "b0", "ars", [0, 100], [1.0, 1.0])]  # logged before the rate
    summary = aggregate([read_run_curve(r) for r in runs])
    piars = summary["piars"]
    assert piars["final_success_rate"] == pytest.approx(0.75)
    assert piars["final_success_rate_stderr"] == pytest.approx(0.25)
    assert piars["success_rate_mean"][0] == pytest.approx(0.0)
    assert summary["ars"]["final_success_rate"] is None


def test_piars_vs_ars_table_shows_success_rates(tmp_path):
    stats = {"piars": {}}
    for seed, final_success in ((0, 0.2), (1, 0.6)):
        run = _fake_run(tmp_path / f"s{seed}", "piars", [0, 50, 100, 150],
                        [0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.4, final_success])
        stats["piars"][seed] = run_statistics(run, 150)
    (row,) = summary_rows(stats, 150)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[5] == "0 % +- 0" and cells[6] == "40 % +- 20"  # first and final success
    old = _fake_run(tmp_path / "old", "piars", [0, 150], [0.0, 1.0])
    (row,) = summary_rows({"piars": {0: run_statistics(old, 150)}}, 150)
    assert "n/a" in row
