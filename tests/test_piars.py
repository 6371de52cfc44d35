"""PI-ARS and end-to-end ARS under the Runner: what each iteration changes, and exact resume.

Most runs are on the synthetic moving-bar task (`piars.experiment.moving_bar`)."""

import numpy as np
import pytest
import torch

from piars.algos.piars import PIARS
from piars.config import PolicyConfig as EnginePolicyConfig
from piars.errors import ConfigError
from piars.experiment.logger import read_metrics
from piars.experiment.moving_bar import moving_bar_config
from piars.experiment.runner import Runner
from piars.runtime.policies import policy_state

config = moving_bar_config


def params(module):
    return {n: p.detach().clone() for n, p in module.named_parameters()}


def test_piars_iteration_updates_head_by_ars_and_encoder_by_pi():
    with Runner(config()) as runner:
        algo = runner.algorithm
        head_names = [n for n, _ in algo.policy.named_parameters() if n.startswith("head.")]
        assert algo.search.flat.names == head_names
        assert algo.search.flat.size == sum(p.numel() for p in algo.policy.head.parameters())
        assert not algo.policy.encoder.normalize  # the engine normalises (V2-t)
        before = params(algo.policy)
        row = runner.iterate()
        after = params(algo.policy)
        # 6 rollouts recorded, 13 observations each; 2 PI steps on phi.
        assert row["replay_episodes_added"] == 6
        assert algo.replay.num_steps == 6 * 13
        assert algo.pi.num_steps == 2
        assert {"pi/infonce", "pi/reward", "pi_s"} <= set(row)
        assert any(not torch.equal(before[n], after[n]) for n in head_names)
        for name in before:
            if name.startswith("encoder."):
                assert not torch.equal(before[name], after[name]), name
        # The next iteration's rollouts use the encoder PI just trained (the one current at
        # the start of that iteration), and PI changes it again after them.
        trained = {n: v.copy() for n, v in policy_state(algo.policy).items()}
        runner.iterate()
        worker = algo.search.backend.worker.policy.state_dict()
        for name, value in trained.items():
            if name.startswith("encoder."):
                np.testing.assert_array_equal(worker[name].numpy(), value)
        assert not np.array_equal(policy_state(algo.policy)["encoder.projection.weight"],
                                  trained["encoder.projection.weight"])
        assert algo.pi.num_steps == 4


def test_pi_batches_use_the_engine_normalisation():
    with Runner(config()) as runner:
        algo = runner.algorithm
        runner.iterate()
        snapshot = algo.search.normalizer.snapshot()
        raw = algo.replay.sample(4, np.random.default_rng(0))["obs"]
        ours = algo._normalize(raw)
        expected = snapshot(raw)
        for key in ours:
            np.testing.assert_allclose(ours[key], expected[key], rtol=1e-6, atol=1e-6)
        assert not np.allclose(ours["proprio"], raw["proprio"])


def test_end_to_end_ars_searches_every_parameter_without_pi():
    with Runner(config(algo="ars_e2e")) as runner:
        algo = runner.algorithm
        total = sum(p.numel() for p in algo.policy.parameters())
        assert algo.search.flat.size == total
        before = params(algo.policy)
        row = runner.iterate()
        after = params(algo.policy)
        assert not any(key.startswith("pi") for key in row)
        changed = [n for n in before if not torch.equal(before[n], after[n])]
        assert any(n.startswith("encoder.cnns") for n in changed)
        assert any(n.startswith("head.") for n in changed)


def test_resume_repeats_an_uninterrupted_run_exactly(tmp_path):
    with Runner(config(), run_dir=tmp_path / "straight") as straight:
        for _ in range(4):
            straight.iterate()
        algo = straight.algorithm
        reference = (algo.theta.copy(), params(algo.policy), algo.replay.state_dict(),
                     params(algo.pi.aux))
    with Runner(config(), run_dir=tmp_path / "resumed") as first:
        for _ in range(2):
            first.iterate()
        first.save_checkpoint()
    with Runner(config(), run_dir=tmp_path / "resumed") as second:
        assert second.resume() == 2
        algo = second.algorithm
        assert algo.replay.num_steps == first.algorithm.replay.num_steps
        for _ in range(2):
            second.iterate()
        np.testing.assert_array_equal(algo.theta, reference[0])
        for name, value in params(algo.policy).items():
            assert torch.equal(value, reference[1][name]), name
        for name, value in params(algo.pi.aux).items():
            assert torch.equal(value, reference[3][name]), name
        state = algo.replay.state_dict()
        np.testing.assert_array_equal(state["obs"]["proprio"], reference[2]["obs"]["proprio"])
        np.testing.assert_array_equal(state["episodes"], reference[2]["episodes"])


def test_flat_box_observations_work(tmp_path):
    with Runner(config(env_id="Pendulum-v1", horizon=20)) as runner:
        algo = runner.algorithm
        assert algo.policy.encoder.camera_keys == ()
        runner.iterate()
        runner.iterate()
        assert algo.pi.num_steps == 4
        assert algo.replay.num_steps == 2 * 6 * 21
        # Baking the engine's statistics into the network reproduces the normalised rollout.
        snapshot = algo.search.normalizer.snapshot()
        obs = np.array([0.3, -0.2, 1.5], np.float32)
        expected = algo.policy.act(np.asarray(snapshot(obs), np.float32))
        algo.policy.absorb_normalizer(algo.search.normalizer)
        np.testing.assert_allclose(algo.policy.act(obs), expected, rtol=1e-5, atol=1e-6)


def test_bad_configs():
    with pytest.raises(ConfigError, match="record_fraction"):
        PIARS(config(record_fraction=0.0))
    bad = config()
    bad.policy.name = "mlp"
    with pytest.raises(ConfigError, match="policy.name"):
        PIARS(bad)
    bad = config()
    bad.policy.kwargs = {"layers": 3}
    with pytest.raises(ConfigError, match="policy.kwargs"):
        PIARS(bad)
    with pytest.raises(ConfigError, match="pi.k"):
        PIARS(config(k=0))


def test_train_writes_pi_metrics_and_a_checkpoint(tmp_path):
    with Runner(config(iterations=2), run_dir=tmp_path) as runner:
        summary = runner.train()
    assert summary.iterations == 2
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"pi/infonce", "pi/reward", "pi_s", "replay_steps", "grad_split_cosine",
            "step_cosine"} <= set(header)
    rows = read_metrics(tmp_path / "metrics.csv")
    assert np.isnan(rows[0]["step_cosine"]) and -1 <= rows[1]["step_cosine"] <= 1
    assert list((tmp_path / "checkpoints").iterdir())


def test_one_iteration_on_uneven_stepping_stones():
    # The real task: two (1, 24, 32) cameras and 48-d proprio; the replay keeps depth as uint16 mm.
    cfg = config(env_id="piars/UnevenSteppingStones-v1", horizon=6, k=2, batch_size=8)
    cfg.policy = EnginePolicyConfig(name="visual")
    cfg.ars.num_directions, cfg.ars.top_directions = 1, 1
    cfg.ars.noise_table_size = 50_000
    with Runner(cfg) as runner:
        algo = runner.algorithm
        assert algo.policy.encoder.camera_keys == ("depth_front", "depth_rear")
        row = runner.iterate()
        assert algo.replay._obs["depth_front"].dtype == np.uint16
        assert algo.pi.num_steps == 2 and np.isfinite(row["pi/infonce"])
        depth = algo.replay.sample(4, np.random.default_rng(0))["obs"]["depth_front"]
        assert depth.shape == (4, 1, 24, 32) and depth.max() > 0  # (B, C, H, W)
