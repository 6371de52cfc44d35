"""algo=dagger: the oracle labels in the workers, the binned head chooses, training, resume,
backends, config errors and init_from into PI-ARS."""

import numpy as np
import pytest
import torch

from piars.algos.dagger import DAggerConfig, imitation_loss, step_weights
from piars.config import load_config
from piars.envs.oracle import OracleParams, SteppingStoneOracle
from piars.errors import ConfigError
from piars.experiment.runner import Runner
from piars.nets.head import PolicyHead, bin_centres, decode_bins, two_hot
from piars.runtime.episodes import run_episode
from piars.runtime.policies import policy_state
from piars.runtime.rollout import RolloutSpec

# Rounds of 2 one-second episodes (20 steps) on the uneven stones: a few seconds each.
TINY = ["env.kwargs.time_limit_s=1.0", "env.max_episode_steps=20",
        "dagger.episodes_per_round=2", "dagger.batch_size=16", "dagger.epochs=2",
        "eval.episodes=1", "eval.every=1", "eval.max_episode_steps=20", "eval.seed=7",
        "dagger.gradient_steps=null", "backend.name=serial", "train.progress=false"]


def tiny(*overrides):
    return load_config("dagger_stones", overrides=[*TINY, *overrides])


def algorithm_state(runner):
    algo = runner.algorithm
    return policy_state(algo.policy), algo.normalizer.state_dict(), algo.dataset.state_dict()


def assert_same_state(a, b):
    (policy_a, norm_a, data_a), (policy_b, norm_b, data_b) = a, b
    assert policy_a.keys() == policy_b.keys()
    for name in policy_a:
        np.testing.assert_array_equal(policy_a[name], policy_b[name], err_msg=name)
    assert repr(norm_a) == repr(norm_b)
    for key in ("episodes", "actions", "rewards"):
        np.testing.assert_array_equal(data_a[key], data_b[key], err_msg=key)
    for key in data_a["obs"]:
        np.testing.assert_array_equal(data_a["obs"][key], data_b["obs"][key], err_msg=key)
    np.testing.assert_array_equal(data_a["lifting"], data_b["lifting"])


def test_a_teacher_rollout_is_the_oracle_reading_the_workers_env():
    """beta 1: the worker executes the oracle's actions, as the oracle alone would on that
    course, and returns them as labels with the legs lifting off; beta 0: the student acts
    and the oracle still labels every step."""
    cfg = tiny()
    with Runner(cfg) as runner:
        algo = runner.algorithm
        seed = 12345
        by_teacher, by_student = algo.run([
            RolloutSpec(0, 0, -1, seed, train=True, record=True, beta=1.0, mix_seed=1),
            RolloutSpec(1, 0, -1, seed, train=True, record=True, beta=0.0, mix_seed=1)])
        env = algo.backend.worker.env
        oracle = SteppingStoneOracle()
        alone = run_episode(env, lambda obs: np.asarray(oracle.act(env), np.float32), seed)
    t = by_teacher.trajectory
    assert t.teacher_acted.all() and by_teacher.steps == alone.steps
    np.testing.assert_array_equal(t.actions, t.labels)
    assert by_teacher.raw_return == alone.episode_return
    assert t.lifting.shape == (by_teacher.steps, 4) and t.lifting.any()
    s = by_student.trajectory
    assert not s.teacher_acted.any() and s.labels.shape == (by_student.steps, 20)
    np.testing.assert_array_equal(s.actions[0], np.zeros(20, np.float32))  # the zero head
    assert not np.array_equal(s.labels, s.actions)


def test_the_teachers_safety_margin_reaches_the_workers_oracle():
    """dagger.teacher_safety_margin_m: the labels are those of an oracle keeping its toes that
    far inside the edges (a wider margin than the default moves some footholds)."""
    seed = 12345
    labels = {}
    for margin in (None, 0.02):
        # 4 s: the robot reaches the first gap's edge
        longer = ["env.kwargs.time_limit_s=4.0", "env.max_episode_steps=80"]
        cfg = tiny(*longer, *([] if margin is None
                              else [f"dagger.teacher_safety_margin_m={margin}"]))
        with Runner(cfg) as runner:
            algo = runner.algorithm
            (result,) = algo.run([RolloutSpec(0, 0, -1, seed, train=True, record=True,
                                              beta=1.0, mix_seed=1)])
            env = algo.backend.worker.env
            params = None if margin is None else OracleParams(safety_margin_m=margin)
            oracle = SteppingStoneOracle(params)
            actions = []

            def act(obs, oracle=oracle, env=env, actions=actions):
                actions.append(np.asarray(oracle.act(env), np.float32))
                return actions[-1]

            run_episode(env, act, seed)
        np.testing.assert_array_equal(result.trajectory.labels, np.stack(actions))
        labels[margin] = result.trajectory.labels
    assert not np.array_equal(labels[None], labels[0.02])
    with pytest.raises(ConfigError, match="teacher_safety_margin_m"):
        DAggerConfig(teacher_safety_margin_m=0.2).validate()


def test_a_tiny_run_trains_and_the_loss_falls(tmp_path):
    cfg = tiny("dagger.epochs=5", "dagger.learning_rate=1e-3", "train.max_iterations=1")
    with Runner(cfg, tmp_path / "run") as runner:
        runner.train()
        algo = runner.algorithm
        first = algo.train_round(2)["dagger/loss"]
        for round_ in range(3, 9):  # more passes over the same 40 labels
            last = algo.train_round(round_)["dagger/loss"]
    assert last < 0.6 * first, (first, last)
    text = (tmp_path / "run" / "metrics.csv").read_text()
    header = text.splitlines()[0].split(",")
    for column in ("dagger/loss", "dagger/loss_cross_entropy", "dagger/liftoff_x_error_m",
                   "teacher_share", "dataset_steps", "eval_success_rate", "beta"):
        assert column in header, column
    assert (tmp_path / "run" / "tensorboard").is_dir()


def test_resume_repeats_an_uninterrupted_run_exactly(tmp_path):
    cfg = tiny("train.max_iterations=3")
    with Runner(cfg, tmp_path / "straight") as straight:
        straight.train()
        reference = algorithm_state(straight)
    cfg = tiny("train.max_iterations=2")
    with Runner(cfg, tmp_path / "resumed") as first:
        first.train()
    cfg = tiny("train.max_iterations=3")
    with Runner(cfg, tmp_path / "resumed") as second:
        assert second.resume() == 2
        second.train(resumed=True)
        assert_same_state(algorithm_state(second), reference)
        assert second.algorithm.gradient_steps == straight.algorithm.gradient_steps


@pytest.fixture(scope="module")
def serial_student():
    with Runner(tiny("train.max_iterations=2")) as runner:
        runner.train()
        return algorithm_state(runner)


@pytest.mark.parametrize("backend", ["pool", "ray"])
def test_pool_and_ray_give_the_serial_runs_student_to_the_bit(serial_student, backend):
    if backend == "ray":
        pytest.importorskip("ray")
    with Runner(tiny("train.max_iterations=2", f"backend.name={backend}",
                     "backend.workers=2")) as runner:
        runner.train()
        assert_same_state(algorithm_state(runner), serial_student)


@pytest.mark.parametrize("overrides, field", [
    (["dagger.teacher=planner"], "dagger.teacher"),
    (["dagger.episodes_per_round=0"], "dagger.episodes_per_round"),
    (["dagger.beta_first=1.5"], "dagger.beta_first"),
    (["dagger.beta_first=0.5", "dagger.beta_min=0.9"], "dagger.beta_min"),
    (["dagger.epochs=0"], "dagger.epochs"),
    (["dagger.capacity_steps=1"], "dagger.capacity_steps"),
    (["dagger.liftoff_weight=0"], "dagger.liftoff_weight"),
    (["dagger.depth_format=png"], "dagger.depth_format"),
    (["dagger.gradient_steps=0"], "dagger.gradient_steps"),
    (["dagger.learning_rate=-1"], "dagger.learning_rate"),
    (["dagger.rounds=3"], "dagger.rounds"),
    (["policy.kwargs.action_bins=4"], "policy.action_bins"),
    (["policy.kwargs.binned_actions=[0, 20]"], "policy.binned_actions"),
])
def test_bad_dagger_values_are_refused_in_one_line(overrides, field):
    with pytest.raises(ConfigError) as caught:
        cfg = load_config("dagger_stones", overrides=overrides)
        with Runner(cfg):  # the network is checked where it is built
            pass
    message = str(caught.value)
    assert field in message and "\n" not in message, message


def test_the_binned_head_picks_a_mode_where_squared_error_averages_two():
    """A synthetic bimodal target: every input comes twice, labelled -0.6 once and +0.6 once
    (stepping short of a gap and past it, both right). Squared error learns their mean, 0,
    which is neither; the binned head's argmax picks one of the two modes."""
    generator = torch.Generator().manual_seed(0)
    features = torch.randn(256, 8, generator=generator).repeat(2, 1)
    modes = torch.cat([torch.full((256,), -0.6), torch.full((256,), 0.6)])
    labels = torch.zeros(512, 2)
    labels[:, 0] = modes   # the bimodal entry
    labels[:, 1] = 0.3     # a plain one, to show both heads regress it
    weights = step_weights(torch.zeros(512, 4, dtype=bool), 2, 10.0)
    outputs = {}
    for bins in (0, 21):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            head = PolicyHead(8, -np.ones(2), np.ones(2), hidden=(32,), binned=(0,), bins=bins)
        optimizer = torch.optim.Adam(head.parameters(), lr=3e-3)
        for _ in range(400):
            loss, _ = imitation_loss(head, features, labels, weights)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        with torch.no_grad():
            outputs[bins] = head(features)
    averaged, chosen = outputs[0][:, 0], outputs[21][:, 0]
    assert averaged.abs().max() < 0.25  # into the gap
    assert (chosen.abs() - 0.6).abs().max() < 0.1  # on one side or the other, every time
    for out in outputs.values():
        assert (out[:, 1] - 0.3).abs().max() < 0.05


def test_two_hot_targets_decode_to_their_value():
    values = torch.tensor([-1.0, -0.97, -0.33, 0.0, 0.51, 0.999, 1.0])
    for bins in (3, 31):
        targets = two_hot(values, bins)
        assert torch.allclose(targets.sum(-1), torch.ones(len(values)))
        decoded = decode_bins(torch.log(targets + 1e-12), bin_centres(bins), 1)
        assert torch.allclose(decoded, values, atol=1e-5)


def test_a_zero_binned_head_starts_at_the_middle_and_exports():
    head = PolicyHead(8, -np.ones(20), np.ones(20), binned=(0, 3, 6, 9, 2, 5, 8, 11),
                      bins=31)
    with torch.no_grad():
        head.mlp[-1].weight.zero_()
        head.mlp[-1].bias.zero_()
        head.start_at_middle()
        out = head(torch.randn(5, 8))
        assert out.abs().max() < 1e-6
        scripted = torch.jit.script(head)
        x = torch.randn(3, 8)
        assert torch.equal(scripted(x), head(x))
    assert sum(p.numel() for p in head.parameters()) == 8 * 64 + 64 + 64 * 32 + 32 + \
        33 * (12 + 8 * 31)


def test_gradient_steps_fix_the_steps_of_a_round(tmp_path):
    with Runner(tiny("dagger.gradient_steps=7", "train.max_iterations=1")) as runner:
        runner.train()
        assert runner.algorithm.gradient_steps == 7  # 40 labels, 3 batches a pass: 3 passes


def test_beta_schedule():
    config = DAggerConfig(beta_first=1.0, beta_decay=0.5, beta_min=0.1)
    assert [config.beta(i) for i in (1, 2, 3, 4, 5)] == [1.0, 0.5, 0.25, 0.125, 0.1]


def test_piars_starts_from_a_dagger_student_and_evaluates_it(tmp_path):
    """init_from takes the student (binned head and normaliser) into PI-ARS, and `piars eval`
    runs a dagger run folder as its rollouts did."""
    from piars.experiment.evaluate import evaluate_run

    source = tmp_path / "student"
    with Runner(tiny("train.max_iterations=1"), source) as runner:
        runner.train()
        student = algorithm_state(runner)
    cfg = load_config("piars_quick", overrides=[
        "env.kwargs.time_limit_s=0.3", "env.max_episode_steps=4", "ars.num_directions=1",
        "ars.top_directions=1", "backend.name=serial", "eval.episodes=0",
        "policy.kwargs.action_bins=31", f"init_from={source}"])
    with Runner(cfg) as runner:
        runner.start()
        search = runner.algorithm.search
        for name, value in student[0].items():
            np.testing.assert_array_equal(policy_state(search.policy)[name], value, name)
        assert repr(search.normalizer.state_dict()) == repr(student[1])
        runner.iterate()
    summary = evaluate_run(source, episodes=1, seed=3, time_limit_s=0.5, write=False)
    assert summary.episodes == 1 and np.isfinite(summary.distance_mean_m)


def test_a_lift_off_that_departs_from_the_stride_weighs_more_per_cm():
    lifting = torch.tensor([[True, False, False, True], [False, False, False, False]])
    labels = torch.zeros(2, 20)
    labels[0, 0] = 0.8   # FR lifts off 6 cm (0.8 x 7.5 cm) past the standing legs' stride
    labels[0, 9] = 0.0   # RL lifts off on the stride
    labels[1, 0] = 0.8   # no leg lifts off: no weight changes
    plain = step_weights(lifting, 20, 10.0)
    weighted = step_weights(lifting, 20, 10.0, labels, stride_change_weight=0.5)
    assert weighted[0, 0] == pytest.approx(10.0 * (1 + 0.5 * 6.0))
    assert weighted[0, 12] == weighted[0, 0]          # FR's swing height too
    assert weighted[0, 9] == pytest.approx(10.0)      # RL: on the stride
    assert torch.equal(weighted[0, [3, 6]], plain[0, [3, 6]])  # standing legs: 1
    assert torch.equal(weighted[1], plain[1])
    assert torch.equal(step_weights(lifting, 20, 10.0, labels, 0.0), plain)
    with pytest.raises(ConfigError, match="stride_change_weight"):
        DAggerConfig(stride_change_weight=-1.0).validate()
