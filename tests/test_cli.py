"""`piars train` and `piars demo`: run folders, resume, one-line errors with exit code 2."""

import subprocess
import sys

import pytest
import yaml

from piars.cli import build_parser, main
from piars.experiment.logger import read_metrics

TINY = ["env.max_episode_steps=20", "ars.num_directions=4", "ars.top_directions=2",
        "eval.episodes=1", "eval.every=1", "ars.noise_table_size=20000",
        "train.checkpoint_every=1", "--backend", "serial", "--no-progress"]


def _error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("piars: error: ")
    return err[0]


def test_train_writes_a_complete_run_folder_and_resumes(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *TINY]
    assert main([*args, "train.max_iterations=2"]) == 0
    for name in ("config.yaml", "metrics.csv", "learning_curve.png"):
        assert (run / name).is_file()
    assert list((run / "tensorboard").iterdir())
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == \
        ["ckpt_00000001.pt", "ckpt_00000002.pt"]
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    for column in ("iteration", "episodes", "env_steps", "return_mean", "return_max",
                   "return_std", "eval_return_mean", "wall_s", "steps_per_s"):
        assert column in header
    assert "run folder:" in capsys.readouterr().out

    # an existing run folder is never overwritten
    before = (run / "metrics.csv").read_bytes()
    assert main([*args, "train.max_iterations=3"]) == 2
    assert "already exists and is not empty" in _error(capsys)
    assert (run / "metrics.csv").read_bytes() == before

    # resume: budgets may change, the algorithm may not
    assert main(["train", "--resume", str(run), "ars.step_size=0.5"]) == 2
    assert "cannot change on --resume" in _error(capsys)
    assert main(["train", "--resume", str(run), "train.max_iterations=3", "--no-progress"]) == 0
    assert [r["iteration"] for r in read_metrics(run / "metrics.csv")] == [1, 2, 3]
    assert "max_iterations: 3" in (run / "config.yaml").read_text()


def test_resume_errors(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path / "missing")]) == 2
    assert "no run folder there" in _error(capsys)
    run = tmp_path / "run"
    assert main(["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *TINY,
                 "train.max_iterations=1"]) == 0
    capsys.readouterr()
    (run / "checkpoints" / "ckpt_00000001.pt").write_bytes(b"garbage")
    assert main(["train", "--resume", str(run)]) == 2
    assert "is corrupt" in _error(capsys)
    (run / "checkpoints" / "ckpt_00000001.pt").unlink()
    assert main(["train", "--resume", str(run)]) == 2
    assert "no checkpoint in" in _error(capsys)


@pytest.mark.parametrize(("extra", "field"), [
    (["ars.top_directions=40"], "ars.top_directions=40"),
    (["ars.step_size=-1"], "ars.step_size"),
    (["env.id=Nope-v1"], "env.id"),
    (["ars.nope=1"], "ars.nope"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, extra, field):
    run = tmp_path / "run"
    assert main(["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *extra]) == 2
    assert field in _error(capsys)
    assert not run.exists()


def test_demo_keeps_an_older_demo_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    old = tmp_path / "runs" / "demo"
    old.mkdir(parents=True)
    (old / "metrics.csv").write_text("iteration\n1\n")
    # the demo's own task is exercised by its preset test; a cheap env keeps this one fast
    assert main(["demo", *TINY, "env.id=Pendulum-v1", "env.kwargs={}",
                 "train.max_iterations=1"]) == 0
    assert (tmp_path / "runs" / "demo" / "learning_curve.png").is_file()
    moved = [p for p in (tmp_path / "runs").iterdir() if p.name.startswith("demo-")]
    assert len(moved) == 1 and (moved[0] / "metrics.csv").read_text() == "iteration\n1\n"


def test_subcommands_are_registered_and_the_console_script_exits_2():
    parser = build_parser()
    assert {"train", "demo"} <= set(parser._subparsers._group_actions[0].choices)
    proc = subprocess.run([sys.executable, "-m", "piars.cli", "train", "--preset", "nope"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        proc.stderr.strip().splitlines()[0]] and "--preset 'nope' is unknown" in proc.stderr


def test_presets_lists_every_preset_with_a_one_line_description(capsys):
    from piars.config import available_presets

    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()
    presets = available_presets()
    assert [line.split()[0] for line in lines] == presets
    for line in lines:
        name, _, description = line.partition(" ")
        assert len(description.strip()) > 20, f"preset {name} has no description"
    # `--preset demo` no longer names something other than what `piars demo` runs
    assert "demo" not in presets and {"piars_demo", "ars_mujoco_demo"} <= set(presets)
    assert {"sac_stones", "pisac_stones"} <= set(presets)


@pytest.mark.parametrize("preset", ["sac_stones", "pisac_stones", "piars_quick"])
def test_print_config_prints_the_resolved_config_and_trains_nothing(preset, tmp_path, capsys,
                                                                     monkeypatch):
    import yaml

    from piars.config import dump_config, load_config

    monkeypatch.chdir(tmp_path)
    assert main(["train", "--preset", preset, "--print-config", "seed=7", "--workers", "3"]) == 0
    out = capsys.readouterr().out
    data = yaml.safe_load(out)
    assert data["seed"] == 7
    # SAC and PI-SAC read no backend section, so their dump leaves it out
    assert ("backend" in data) == (preset == "piars_quick")
    if "backend" in data:
        assert data["backend"]["workers"] == 3
    assert out == dump_config(load_config(preset, overrides=["seed=7", "backend.workers=3"]))
    assert not (tmp_path / "runs").exists()


def test_the_common_budgets_are_flags_that_set_their_config_keys(capsys):
    assert main(["train", "--preset", "piars_quick", "--max-wall-s", "60", "--max-episodes", "7",
                 "--max-iterations", "3", "--print-config"]) == 0
    train = yaml.safe_load(capsys.readouterr().out)["train"]
    assert (train["max_wall_s"], train["max_episodes"], train["max_iterations"]) == (60.0, 7, 3)


def test_train_help_names_the_budgets_the_overrides_and_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--max-wall-s S" in out and "--max-episodes N" in out
    assert "Any config key can be overridden as key=value" in out
    assert "1000 where it sets none" in out and "pool where it sets none" in out


def test_an_unknown_option_is_reported_under_the_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--preset", "piars_quick", "--frobnicate", "60"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "usage: piars train" in err and "unrecognized argument: --frobnicate" in err


def test_a_missing_backend_package_is_refused_before_the_run_folder_is_written(
        tmp_path, capsys, monkeypatch):
    import piars.experiment.runner as runner

    monkeypatch.setattr(runner, "installed", lambda module: module != "ray")
    run = tmp_path / "run"
    args = ["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *TINY]
    assert main([*args, "--backend", "ray"]) == 2
    assert "pip install 'piars[ray]'" in _error(capsys)
    assert not run.exists()


def test_a_folder_left_by_a_failed_start_is_started_again_by_a_rerun_or_a_resume(
        tmp_path, capsys, monkeypatch):
    import piars.experiment.runner as runner
    import piars.extras as extras

    # the backend's own import fails after the folder is written (the preflight let it by)
    monkeypatch.setattr(runner, "preflight", lambda cfg: None)
    monkeypatch.setattr(extras, "installed", lambda module: module != "ray")
    run = tmp_path / "run"
    args = ["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *TINY,
            "train.max_iterations=1"]
    assert main([*args, "--backend", "ray"]) == 2
    capsys.readouterr()
    assert (run / "config.yaml").is_file() and not read_metrics(run / "metrics.csv")
    assert runner.failed_start(run)
    monkeypatch.undo()

    assert main(args) == 0  # the same command, on the serial backend, takes the folder over
    assert "starting it again" in capsys.readouterr().err
    assert [r["iteration"] for r in read_metrics(run / "metrics.csv")] == [1]
    assert not runner.failed_start(run)  # a run with rows and a checkpoint is not taken over
    assert main(args) == 2
    assert "already exists and is not empty" in _error(capsys)


def test_resume_of_a_failed_start_starts_it_with_its_own_config(tmp_path, capsys):
    import piars.experiment.runner as runner

    run = tmp_path / "run"
    assert main(["train", "--preset", "halfcheetah_v2t", "--run-dir", str(run), *TINY,
                 "train.max_iterations=1"]) == 0
    for path in (run / "checkpoints").iterdir():
        path.unlink()
    (run / "metrics.csv").write_text("")
    (run / "learning_curve.png").unlink()
    assert runner.failed_start(run)
    capsys.readouterr()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert [r["iteration"] for r in read_metrics(run / "metrics.csv")] == [1]
    # a user's own file in the folder is never taken over
    (run / "notes.txt").write_text("mine")
    assert not runner.failed_start(run)
