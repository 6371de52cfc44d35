"""init_from=RUN_DIR: a fresh run starts from another run's network and normaliser."""

import numpy as np
import pytest

from piars.config import load_config
from piars.errors import ConfigError
from piars.experiment.checkpoint import list_checkpoints, load_checkpoint
from piars.experiment.pretrained import pretrained_run_dir
from piars.experiment.runner import Runner, preflight
from piars.runtime.policies import policy_state

SHORT = ["env.kwargs.time_limit_s=0.3", "env.max_episode_steps=4"]


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("init_from") / "source"
    with Runner(load_config("piars_tiny", overrides=["seed=4", *SHORT]), run_dir) as runner:
        runner.train()
    (_, checkpoint), = list_checkpoints(run_dir / "checkpoints")
    return run_dir, load_checkpoint(checkpoint)["state"]["algorithm"]


@pytest.mark.parametrize("algo", ["piars", "ars_e2e"])
def test_a_fresh_start_takes_the_source_network_and_normaliser(source_run, algo, capsys):
    run_dir, source = source_run
    cfg = load_config("piars_tiny", overrides=["seed=9", *SHORT, f"init_from={run_dir}"])
    if algo == "ars_e2e":  # the same network searched whole, without PI-ARS's sections
        cfg.algo, cfg.extra = algo, {}
        cfg.ars.noise_table_size = 1_000_000
    with Runner(cfg) as runner:
        search = runner.algorithm.search
        before = search.theta.copy()
        runner.start()
        state = policy_state(search.policy)
        assert set(state) == set(source["policy"])
        for name, value in source["policy"].items():
            assert np.array_equal(state[name], value), name
        assert not np.array_equal(search.theta, before)  # seed 9 drew another network
        moments = search.normalizer.state_dict()["moments"]
        assert moments and moments.keys() == source["normalizer"]["moments"].keys()
        for key, value in source["normalizer"]["moments"].items():
            assert repr(moments[key]) == repr(value), key
        runner.iterate()  # and it trains on from there
    assert "starting from the network of" in capsys.readouterr().err


def test_a_resumed_run_keeps_its_own_network(source_run, tmp_path):
    run_dir, source = source_run
    cfg = load_config("piars_tiny", overrides=["seed=9", *SHORT])
    with Runner(cfg, tmp_path / "own") as own:
        own.train()
        trained = own.algorithm.search.theta.copy()
    cfg.init_from = str(run_dir)
    with Runner(cfg, tmp_path / "own") as resumed:
        resumed.resume()
        resumed.start()
        assert np.array_equal(resumed.algorithm.search.theta, trained)


def test_bad_init_from_fails_in_one_line_before_a_run_starts(source_run, tmp_path):
    run_dir, _ = source_run
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match=r"^init_from='.*empty': RUN_DIR .* not a run folder"):
        preflight(load_config("piars_tiny", overrides=[f"init_from={tmp_path / 'empty'}"]))
    wider = load_config("piars_tiny", overrides=[*SHORT, f"init_from={run_dir}",
                                                 "policy.kwargs.head_hidden=[16]"])
    with Runner(wider) as runner, pytest.raises(ConfigError, match=r"^init_from: the network "
                                                "differs from this run's at 'head"):
        runner.start()
    with pytest.raises(ConfigError, match="init_from is not supported by algo=sac"):
        preflight(load_config("sac_stones", overrides=[f"init_from={run_dir}"]))


def test_a_run_of_an_earlier_piars_is_a_starting_point_too():
    # the shipped policy's checkpoint is of an earlier piars: its network state has a var
    # buffer per normaliser key, its normaliser no min_std (the legacy rule)
    shipped = pretrained_run_dir("uneven_stepping_stones")
    (_, checkpoint), = list_checkpoints(shipped / "checkpoints")
    source = load_checkpoint(checkpoint)["state"]["algorithm"]
    assert any(name.endswith(".var") for name in source["policy"])
    cfg = load_config("piars_tiny", overrides=["env.id=piars/UnevenSteppingStones-v0",
                                               f"init_from={shipped}"])
    with Runner(cfg) as runner:
        runner.start()
        search = runner.algorithm.search
        state = policy_state(search.policy)
        assert set(state) == {name for name in source["policy"] if not name.endswith(".var")}
        for name, value in state.items():
            assert np.array_equal(value, source["policy"][name]), name
        assert search.normalizer.min_std is None  # it goes on with the rule it was trained by
        moments = search.normalizer.state_dict()["moments"]
        for key, value in source["normalizer"]["moments"].items():
            assert repr(moments[key]) == repr(value), key
