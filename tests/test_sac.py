"""SAC and PI-SAC: gradient routing to phi, replay transitions, learning, exact resume, CLI."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from piars.algos.pi import PIConfig
from piars.algos.sac import SACAgent, SACConfig
from piars.algos.sac_algorithm import SAC
from piars.cli import main
from piars.config import (
    Config,
    EnvConfig,
    EvalConfig,
    PolicyConfig,
    TrainConfig,
    load_config,
)
from piars.errors import ConfigError
from piars.experiment.logger import read_metrics
from piars.experiment.moving_bar import MovingBarEnv
from piars.experiment.runner import Runner
from piars.nets.policy import VisualPolicyConfig
from piars.nets.sac_heads import squashed_log_prob
from piars.runtime.replay import ReplayConfig, TransitionReplay

ENV_ID = "piars_test/SACBar-v0"
# the moving bar, where an episode whose bar starts at column 0 terminates after 6 steps (the
# others at the time limit), so both kinds of episode end appear
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=MovingBarEnv, kwargs={"end_after_steps": 6})


def bar_config(algo="pisac", iterations=3, **sac):
    values = {"steps_per_iteration": 16, "batch_size": 8, "learning_starts": 8,
              "train_freq": 2, "critic_hidden": [32, 32], **sac}
    extra = {"sac": SACConfig(**values), "replay": ReplayConfig(capacity_steps=500)}
    if algo == "pisac":
        extra["pi"] = PIConfig(k=3, batch_size=8)
    return Config(algo=algo, seed=5, env=EnvConfig(id=ENV_ID, max_episode_steps=12),
                  policy=PolicyConfig(name="visual", kwargs={"latent_dim": 16,
                                                             "camera_features": 8}),
                  eval=EvalConfig(every=2, episodes=2),
                  train=TrainConfig(max_iterations=iterations, checkpoint_every=1,
                                    progress=False),
                  extra=extra)


def fake_batch(agent, batch=6, k=3, seed=0):
    rng = np.random.default_rng(seed)

    def obs():
        return {key: rng.uniform(0.5, 2.5, (batch, *shape)).astype(np.float32)
                for key, shape in agent.encoder.observation_shapes.items()}

    return {"obs": obs(), "next_obs": obs(),
            "actions": rng.uniform(-1, 1, (batch, agent.action_dim)).astype(np.float32),
            "rewards": rng.normal(size=batch).astype(np.float32),
            "terminal": (rng.random(batch) < 0.3).astype(np.float32)}, {
            "obs": obs(), "next_obs": obs(),
            "actions": rng.uniform(-1, 1, (batch, k, agent.action_dim)).astype(np.float32),
            "rewards": rng.normal(size=(batch, k)).astype(np.float32)}


def make_agent(pi=True, **sac):
    env = MovingBarEnv(end_after_steps=6)
    shapes = {key: space.shape for key, space in env.observation_space.spaces.items()}
    return SACAgent(shapes, env.action_space, SACConfig(critic_hidden=[32, 32], **sac),
                    VisualPolicyConfig(latent_dim=16, camera_features=8),
                    torch.Generator().manual_seed(0), PIConfig(k=3, batch_size=6) if pi else None,
                    torch.Generator().manual_seed(1))


def encoder_grad_norms(agent):
    return {name: (0.0 if p.grad is None else float(p.grad.norm()))
            for name, p in agent.encoder.named_parameters()}


def zero_all(agent):
    for module in (agent.encoder, agent.actor, agent.critic, agent.pi.aux):
        module.zero_grad(set_to_none=True)


def test_pisac_encoder_gets_gradients_from_critic_and_pi_and_none_from_actor():
    agent = make_agent()
    batch, pi_batch = fake_batch(agent)
    gen = torch.Generator().manual_seed(3)
    cnn_names = [n for n in encoder_grad_norms(agent) if n.startswith("cnns.")]
    assert cnn_names and "projection.weight" in encoder_grad_norms(agent)

    zero_all(agent)
    agent.critic_loss(batch, gen)[0].backward()
    critic = encoder_grad_norms(agent)
    assert all(v > 0 for v in critic.values()), critic

    zero_all(agent)
    agent.actor_loss(batch, gen)[0].backward()
    actor = encoder_grad_norms(agent)
    assert all(v == 0.0 for v in actor.values()), actor
    assert all(p.grad is not None and float(p.grad.norm()) > 0 for p in agent.actor.parameters())

    zero_all(agent)
    agent.pi.total_loss(agent.pi.losses(pi_batch)).backward()
    pi = encoder_grad_norms(agent)
    assert all(v > 0 for v in pi.values()), pi


def test_actor_step_alone_leaves_phi_and_critics_unchanged():
    agent = make_agent(pi=False)
    batch, _ = fake_batch(agent)
    before = [p.detach().clone() for p in [*agent.encoder.parameters(),
                                           *agent.critic.parameters()]]
    actor_before = [p.detach().clone() for p in agent.actor.parameters()]
    loss, _ = agent.actor_loss(batch, torch.Generator().manual_seed(0))
    agent._step(agent.actor_optimizer, loss, agent._actor_params)
    after = [*agent.encoder.parameters(), *agent.critic.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(before, after, strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters(),
                                                        strict=True))


def test_update_moves_targets_by_polyak_and_copies_normaliser():
    agent = make_agent(pi=False, tau=0.25)
    batch, _ = fake_batch(agent)
    agent.encoder.normalizer.update(batch["obs"])
    online = [p.detach().clone() for p in agent.critic.parameters()]
    target = [p.detach().clone() for p in agent.target_critic.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(online, target, strict=True))
    info = agent.update(batch, torch.Generator().manual_seed(0))
    for old, new, tp in zip(online, agent.critic.parameters(), agent.target_critic.parameters(),
                            strict=True):
        torch.testing.assert_close(tp, 0.75 * old + 0.25 * new.detach())
    for b, tb in zip(agent.encoder.buffers(), agent.target_encoder.buffers(), strict=True):
        assert torch.equal(b, tb)
    assert {"critic_loss", "actor_loss", "alpha", "alpha_loss", "entropy"} <= set(info)
    assert info["alpha"] != 1.0  # the temperature learned


def test_squashed_log_prob_matches_torch_transformed_distribution():
    gen = torch.Generator().manual_seed(0)
    mean = torch.randn(5, 3, generator=gen)
    log_std = torch.randn(5, 3, generator=gen) * 0.5
    u = mean + torch.randn(5, 3, generator=gen) * log_std.exp() * 3
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mean, log_std.exp()),
        [torch.distributions.TanhTransform(cache_size=1)])
    expected = dist.log_prob(torch.tanh(u)).sum(-1)
    torch.testing.assert_close(squashed_log_prob(u, mean, log_std), expected, atol=1e-4,
                               rtol=1e-4)


def test_deterministic_policy_is_the_paper_network_of_the_mean_action():
    agent = make_agent(pi=False)
    batch, _ = fake_batch(agent)
    policy = agent.deterministic_policy()
    one = {key: value[0] for key, value in batch["obs"].items()}
    np.testing.assert_allclose(policy.act(one), agent.to_env(agent.act(one, deterministic=True)),
                               atol=1e-6)
    assert policy.parameter_counts()["encoder"] == sum(p.numel()
                                                       for p in agent.encoder.parameters())


def test_transition_replay_terminal_flags_and_round_trip():
    replay = TransitionReplay(40, 3, {"proprio": (2,)}, 1)
    for length, terminated in ((5, True), (4, False), (2, True)):  # the last is shorter than k
        obs = {"proprio": np.arange(2 * (length + 1), dtype=np.float32).reshape(-1, 2)}
        replay.add_episode(obs, np.zeros((length, 1)), np.arange(length, dtype=np.float32),
                           terminated=terminated)
    assert replay.num_transitions == 9 and replay.episodes_skipped == 1
    batch = replay.sample_transitions(500, np.random.default_rng(0))
    # the terminal flag is 1 exactly on the last transition (reward 4) of the first episode
    terminal_rewards = set(batch["rewards"][batch["terminal"] == 1.0].tolist())
    assert terminal_rewards == {4.0}
    assert set(batch["rewards"].tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0}
    np.testing.assert_array_equal(batch["next_obs"]["proprio"], batch["obs"]["proprio"] + 2)
    copy = TransitionReplay(40, 3, {"proprio": (2,)}, 1)
    copy.load_state_dict(replay.state_dict())
    again = copy.sample_transitions(500, np.random.default_rng(0))
    for key in ("rewards", "terminal", "actions"):
        np.testing.assert_array_equal(again[key], batch[key])


def _agent_tensors(runner):
    state = runner.algorithm.agent.state_dict()
    return {f"{part}.{name}": value for part in ("encoder", "actor", "critic", "target_encoder",
                                                 "target_critic")
            for name, value in state[part].items()} | {"log_alpha": state["log_alpha"]}


@pytest.mark.parametrize("algo", ["sac", "pisac"])
def test_resume_repeats_the_uninterrupted_run(tmp_path, algo):
    with Runner(bar_config(algo, iterations=3)) as straight:
        straight.train()
        reference = _agent_tensors(straight)
        ref_sample = straight.algorithm.replay.sample_transitions(16, np.random.default_rng(1))
    run_dir = tmp_path / "run"
    with Runner(bar_config(algo, iterations=2), run_dir) as first:
        first.train()
    resumed_cfg = bar_config(algo, iterations=3)
    with Runner(resumed_cfg, run_dir) as second:
        assert second.resume() == 2
        second.train(resumed=True)
        assert second.env_steps == straight.env_steps and second.episodes == straight.episodes
        agent, reference_agent = second.algorithm.agent, straight.algorithm.agent
        assert agent.gradient_steps == reference_agent.gradient_steps > 0
        if algo == "pisac":
            assert agent.pi.num_steps == reference_agent.pi.num_steps > 0
        got = _agent_tensors(second)
        sample = second.algorithm.replay.sample_transitions(16, np.random.default_rng(1))
    assert got.keys() == reference.keys()
    for name in reference:
        assert torch.equal(got[name], reference[name]), name
    np.testing.assert_array_equal(sample["rewards"], ref_sample["rewards"])
    rows = read_metrics(run_dir / "metrics.csv")
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert math.isfinite(rows[1]["eval_return_mean"]) and math.isfinite(rows[2]["critic_loss"])
    if algo == "pisac":
        assert math.isfinite(rows[2]["pi/infonce"])


def test_cli_trains_and_resumes_pisac(tmp_path):
    run_dir = tmp_path / "cli"
    common = ["algo=pisac", f"env.id={ENV_ID}", "env.max_episode_steps=12",
              "sac.steps_per_iteration=12", "sac.batch_size=4", "sac.learning_starts=0",
              "pi.k=2", "pi.batch_size=4", "policy.kwargs.latent_dim=8",
              "policy.kwargs.camera_features=4", "replay.capacity_steps=200",
              "eval.every=1", "eval.episodes=1", "train.progress=false"]
    assert main(["train", "--run-dir", str(run_dir), *common, "train.max_iterations=1"]) == 0
    assert main(["train", "--resume", str(run_dir), "train.max_iterations=2"]) == 0
    rows = read_metrics(run_dir / "metrics.csv")
    assert [r["iteration"] for r in rows] == [1, 2]
    assert (run_dir / "checkpoints" / "ckpt_00000002.pt").is_file()
    assert (run_dir / "learning_curve.png").is_file()


def test_bad_sac_settings_raise_config_error():
    with pytest.raises(ConfigError, match="sac.encoder"):
        SAC(bar_config("sac", encoder="resnet"), use_pi=False)
    with pytest.raises(ConfigError, match="sac.nonsense"):
        load_config(None, None, ["algo=sac", "sac.nonsense=1"])
    with pytest.raises(ConfigError, match="sac.tau"):
        SAC(bar_config("sac", tau=0.0), use_pi=False)
    with pytest.raises(ConfigError, match="sac.encoder=identity"):
        SAC(bar_config("sac", encoder="identity"), use_pi=False)
    with pytest.raises(ConfigError, match="policy.name"):
        load_config(None, None, ["algo=sac", "policy.name=nonexistent"])


def test_pisac_runs_on_uneven_stepping_stones():
    cfg = load_config(None, None, [
        "algo=pisac", "env.id=piars/UnevenSteppingStones-v1", "env.max_episode_steps=6",
        "sac.steps_per_iteration=6", "sac.batch_size=4", "sac.learning_starts=0",
        "pi.k=2", "pi.batch_size=4", "replay.capacity_steps=100", "eval.episodes=0",
        "train.progress=false"])
    with Runner(cfg) as runner:
        row = runner.iterate()
        row = runner.iterate()
    assert row["env_steps"] == 12 and math.isfinite(row["critic_loss"])
    assert math.isfinite(row["pi/infonce"])
    assert runner.algorithm.agent.encoder.camera_keys == ("depth_front", "depth_rear")


def test_sac_learns_pendulum():
    """3200 steps of SAC (small networks, lr 3e-3) swing Pendulum up: about -1450 -> -300."""
    cfg = load_config(None, None, [
        "algo=sac", "env.id=Pendulum-v1", "env.max_episode_steps=200", "seed=0",
        "sac.steps_per_iteration=400", "sac.encoder=identity", "sac.actor_hidden=[32,32]",
        "sac.critic_hidden=[32,32]", "sac.actor_activation=relu", "sac.learning_rate=3e-3",
        "sac.batch_size=64", "policy.kwargs.normalize_observations=false", "eval.episodes=4",
        "eval.every=100", "train.max_iterations=8", "train.progress=false"])
    with Runner(cfg) as runner:
        before = runner.evaluate(0).return_mean
        summary = runner.train()
        after = runner.evaluate(0).return_mean
    assert summary.env_steps == 3200
    assert before < -1000
    assert after > before + 500, (before, after)


def test_sac_evaluates_at_the_evaluation_horizon():
    cfg = load_config(None, None, [
        "algo=sac", "env.id=Pendulum-v1", "env.max_episode_steps=10", "sac.encoder=identity",
        "sac.steps_per_iteration=10", "sac.learning_starts=5", "sac.batch_size=4",
        "eval.episodes=1", "eval.max_episode_steps=17", "train.progress=false"])
    with Runner(cfg) as runner:
        assert [e.steps for e in runner.algorithm.evaluate([3])] == [17]
