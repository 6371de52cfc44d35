"""The evaluation protocol: `piars sweep` draws and runs trials, `piars plot` aggregates them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from piars.cli import main
from piars.errors import ConfigError
from piars.experiment.compare import aggregate, parse_references, read_run_curve
from piars.experiment.sweep import draw_trials

TINY = ["env.id=Pendulum-v1", "env.max_episode_steps=30", "ars.num_directions=2",
        "ars.top_directions=2", "train.max_iterations=2", "eval.every=1", "eval.episodes=1",
        "train.max_wall_s=null", "--backend", "serial", "--no-progress"]


def test_draws_are_seeded_and_in_the_paper_range():
    a, b = draw_trials(30, seed=3), draw_trials(30, seed=3)
    assert a == b
    assert draw_trials(30, seed=4) != a
    for d in a:
        assert 0.005 <= d.noise_std <= 0.05 and 0.005 <= d.step_size <= 0.05
    assert len({d.seed for d in a}) == 30


def test_sweep_runs_trials_skips_finished_ones_and_refuses_another_sweep(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--preset", "ars_mujoco_demo", *TINY, "--trials", "2", "--out", str(out)]
    assert main(args) == 0
    spec = json.loads((out / "sweep.json").read_text())
    for i, trial in enumerate(spec["trials"]):
        cfg = yaml.safe_load((out / f"trial-{i:02d}" / "config.yaml").read_text())
        assert cfg["ars"]["noise_std"] == pytest.approx(trial["noise_std"])
        assert cfg["ars"]["step_size"] == pytest.approx(trial["step_size"])
        assert cfg["seed"] == trial["seed"]
        assert (out / f"trial-{i:02d}" / "trial_done.json").is_file()
    before = (out / "trial-00" / "metrics.csv").read_text()
    capsys.readouterr()
    assert main(args) == 0
    assert "already finished" in capsys.readouterr().err
    assert (out / "trial-00" / "metrics.csv").read_text() == before
    # a different sweep must not mix its trials into this folder
    other = ["sweep", "--preset", "ars_mujoco_demo", *TINY, "--trials", "3", "--out", str(out)]
    assert main(other) == 2
    assert "holds a different sweep" in capsys.readouterr().err
    # the drawn fields cannot be overridden
    assert main(["sweep", "--preset", "ars_mujoco_demo", "ars.noise_std=0.1", "--out",
                 str(tmp_path / "x")]) == 2


def _fake_run(path, algo, episodes, returns):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump({"algo": algo, "env": {"id": "X"}}))
    lines = ["iteration,episodes,eval_return_mean"]
    lines += [f"{i},{e},{r}" for i, (e, r) in enumerate(zip(episodes, returns, strict=True))]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    return path


def test_aggregate_gives_mean_and_standard_error_per_algorithm(tmp_path):
    runs = [
        _fake_run(tmp_path / "a0", "piars", [0, 100, 200], [0.0, 1.0, 2.0]),
        _fake_run(tmp_path / "a1", "piars", [0, 100, 200, 300], [0.0, 3.0, 4.0, 9.0]),
        _fake_run(tmp_path / "b0", "ars", [0, 100, 200], [1.0, 1.0, 1.0]),
    ]
    summary = aggregate([read_run_curve(r) for r in runs])
    assert set(summary) == {"piars", "ars"}
    p = summary["piars"]
    assert p["runs"] == 2
    assert p["episodes"][-1] == 200  # stops where the shortest run stops
    assert p["final_mean"] == pytest.approx(3.0)
    assert p["final_stderr"] == pytest.approx(np.std([2.0, 4.0], ddof=1) / math.sqrt(2))
    # step-function reading: just below 100 episodes both runs still show their first value
    below = max(i for i, e in enumerate(p["episodes"]) if e < 100)
    assert p["mean"][below] == pytest.approx(0.0)
    assert summary["ars"]["final_stderr"] == 0.0


def test_plot_command_writes_png_svg_and_json(tmp_path, capsys):
    runs = [_fake_run(tmp_path / f"r{i}", "ars", [0, 10], [0.0, float(i)]) for i in range(3)]
    out = tmp_path / "fig" / "cmp.png"
    assert main(["plot", *map(str, runs), "--out", str(out), "--reference", "1.5"]) == 0
    for suffix in (".png", ".svg", ".json"):
        assert out.with_suffix(suffix).stat().st_size > 0
    assert "ars: n=3" in capsys.readouterr().out
    assert main(["plot", str(tmp_path / "missing")]) == 2


def test_reference_lines_are_labelled_and_checked(tmp_path):
    assert parse_references(["1.5", "action 0=0.4", "oracle=3"]) == [
        ("return", "oracle", 1.5), ("return", "action 0", 0.4), ("return", "oracle", 3.0)]
    assert parse_references(["distance:oracle=9.6", "success:0.5", "a:b=1"], "x", "distance") == [
        ("distance", "oracle", 9.6), ("success", "x", 0.5), ("distance", "a:b", 1.0)]
    with pytest.raises(ConfigError, match="--reference 'oracle=fast'"):
        parse_references(["oracle=fast"])
    runs = [_fake_run(tmp_path / f"r{i}", "ars", [0, 10], [0.0, float(i)]) for i in range(2)]
    out = tmp_path / "cmp.png"
    assert main(["plot", *map(str, runs), "--out", str(out), "--reference", "oracle=3.1",
                 "--reference", "action0=0.7"]) == 0
    svg = out.with_suffix(".svg").read_text()
    assert "oracle" in svg and "action0" in svg


def _fake_eval_run(path, algo, episodes, distances, successes):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump({"algo": algo, "env": {"id": "X"}}))
    lines = ["iteration,episodes,eval_return_mean,eval_distance_mean_m,eval_success_rate"]
    lines += [f"{i},{e},{d / 2},{d},{s}"
              for i, (e, d, s) in enumerate(zip(episodes, distances, successes, strict=True))]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    return path


def test_distance_and_success_panels_with_their_own_reference_lines(tmp_path, capsys):
    runs = [_fake_eval_run(tmp_path / "p0", "piars", [0, 100], [1.0, 3.0], [0.0, 0.2]),
            _fake_eval_run(tmp_path / "p1", "piars", [0, 100], [1.0, 5.0], [0.0, 0.4])]
    summary = aggregate([read_run_curve(r) for r in runs])["piars"]
    assert summary["final_distance_m"] == pytest.approx(4.0)
    assert summary["final_distance_stderr_m"] == pytest.approx(1.0)
    assert summary["final_success_rate"] == pytest.approx(0.3)
    assert summary["final_mean"] == pytest.approx(2.0)  # the return column
    out = tmp_path / "fig.png"
    assert main(["plot", *map(str, runs), "--out", str(out), "--metric", "distance", "success",
                 "--reference", "distance:oracle-distance-line=9.6",
                 "--reference", "success:action0-success-line=0"]) == 0
    assert "distance 4.000 +- 1.000 m" in capsys.readouterr().out
    svg = out.with_suffix(".svg").read_text()
    assert "distance travelled" in svg and "success rate" in svg
    assert "oracle-distance-line" in svg and "action0-success-line" in svg
    assert "evaluation return" not in svg  # only the panels asked for
    # a run folder of an older version, without the distance column, plots with a gap
    old = _fake_run(tmp_path / "old", "ars", [0, 10], [0.0, 1.0])
    assert aggregate([read_run_curve(old)])["ars"]["final_distance_m"] is None
    with pytest.raises(SystemExit) as bad:  # argparse names the allowed metrics
        main(["plot", str(old), "--out", str(tmp_path / "old.png"), "--metric", "speed"])
    assert bad.value.code == 2
    assert "choose from 'return', 'distance', 'success'" in capsys.readouterr().err


def _task_run(path, algo, task, returns):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump({"algo": algo, "env": {"id": task}}))
    lines = ["iteration,episodes,eval_return_mean"]
    lines += [f"{i},{10 * i},{r}" for i, r in enumerate(returns)]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")
    return path


def test_plot_writes_beside_its_runs_or_where_out_says(tmp_path, capsys, monkeypatch):
    runs = [_fake_run(tmp_path / "sweep" / f"trial-{i}", "ars", [0, 10], [0.0, 1.0 + i])
            for i in range(2)]
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["plot", *map(str, runs)]) == 0
    assert (tmp_path / "sweep" / "comparison.png").is_file()
    assert (tmp_path / "sweep" / "comparison.json").is_file()
    assert not any(elsewhere.iterdir())
    (tmp_path / "figs").mkdir()
    assert main(["plot", *map(str, runs), "--out", str(tmp_path / "figs")]) == 0
    assert (tmp_path / "figs" / "comparison.svg").is_file()
    capsys.readouterr()
    assert main(["plot", *map(str, runs), "--out", str(tmp_path / "x.pdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "x.pdf" in err[0] and ".png" in err[0]


def test_runs_of_different_tasks_get_a_panel_each_never_one_average(tmp_path, capsys):
    runs = [_task_run(tmp_path / "a", "ars", "piars/UnevenSteppingStones-v0", [0.0, 2.0]),
            _task_run(tmp_path / "b", "ars", "piars/QuincuncialPiles-v0", [0.0, 8.0])]
    summary = aggregate([read_run_curve(r) for r in runs])
    assert set(summary) == {"ars on piars/UnevenSteppingStones-v0",
                            "ars on piars/QuincuncialPiles-v0"}
    assert [g["final_mean"] for g in summary.values()] == [8.0, 2.0]
    out = tmp_path / "cmp.png"
    assert main(["plot", *map(str, runs), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "one row of panels per task" in captured.err
    svg = out.with_suffix(".svg").read_text()
    # a panel titled with each task
    assert "piars/UnevenSteppingStones-v0" in svg and "piars/QuincuncialPiles-v0" in svg


def test_one_run_is_labelled_as_the_run_not_a_mean_and_standard_error(tmp_path, capsys):
    run = _fake_run(tmp_path / "r", "ars", [0, 10], [0.0, 1.0])
    out = tmp_path / "one.png"
    assert main(["plot", str(run), "--out", str(out)]) == 0
    assert "one run: no s.e." in capsys.readouterr().out
    svg = out.with_suffix(".svg").read_text()
    assert "(one run)" in svg and "s.e." not in svg
