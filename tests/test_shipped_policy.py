"""The policies shipped in the package: each repeats on its check courses what its policy.json
says it did when it was shipped (`benchmarks/ship_policy.py`), and the one shipped from a
campaign is that campaign's best PI-ARS run (`piars.experiment.campaign.best_run`) with the
figures docs/results/campaign.json gives it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from piars.cli import DEMO_PRESET, main
from piars.config import load_config
from piars.deploy import (
    ControlLoop,
    ExportedPolicy,
    LogRecorder,
    ReplayRobot,
    SimRobot,
    TrainingTimePolicy,
)
from piars.experiment.campaign import best_run
from piars.experiment.evaluate import evaluate_run
from piars.experiment.pretrained import (
    available,
    metadata,
    package_size_bytes,
    pretrained_run_dir,
    shipped_for,
)
from piars.experiment.run_folder import load_trained_policy

ROOT = Path(__file__).parents[1]
CAMPAIGN = json.loads((ROOT / "docs" / "results" / "campaign.json").read_text())
CHECKED_COURSES = 5  # the first courses of each policy's check, repeated here


def test_a_policy_is_shipped_for_each_task_the_campaign_names():
    assert CAMPAIGN.get("shipped"), "docs/results/campaign.json names no shipped policy"
    for task, shipped in CAMPAIGN["shipped"].items():
        assert shipped["name"] in available()
        info = metadata(shipped["name"])
        best = best_run(CAMPAIGN, task)
        assert info["source_run"] == best["run_dir"] == shipped["source_run"]
        assert info["final_distance_m"] == pytest.approx(best["final_distance_m"])
        assert info["final_success_rate"] == pytest.approx(best["final_success_rate"])
        assert info["check"] == shipped["check"]


@pytest.mark.parametrize("name", available())
def test_a_shipped_policy_repeats_its_check_courses(name):
    info = metadata(name)
    check = info["check"]  # measured when shipped, with the code of that day
    episodes = min(CHECKED_COURSES, check["episodes"])
    summary = evaluate_run(pretrained_run_dir(name), episodes=episodes, seed=check["seed"],
                           time_limit_s=check["time_limit_s"], write=False)
    # The same code on the same courses repeats the rollouts (the check's courses are the
    # first of its seed stream); the margin allows for a BLAS that rounds differently on
    # another CPU (one course's fall moved by about a metre).
    expected = check["distances_m"][:episodes]
    assert summary.distance_mean_m == pytest.approx(sum(expected) / episodes, abs=0.25)
    crossed = sum(r.success for r in summary.results)
    if "successes" in check:  # per course
        assert crossed == pytest.approx(sum(check["successes"][:episodes]), abs=1)
    else:  # an older record: the rate over all its courses, all of them repeated here
        assert episodes == check["episodes"]
        assert crossed == pytest.approx(check["success_rate"] * episodes, abs=1)
    assert package_size_bytes(pretrained_run_dir(name)) < 5e6


@pytest.mark.parametrize("name", available())
def test_a_shipped_policy_renders_exports_and_drives_the_deploy_loop(name, tmp_path):
    """`render` and `export --pretrained NAME` work on it, and on the robot side of the deploy
    loop the exported file sends, on the same raw 640x480 frames, the commands that the
    training-time policy sent (the simulator seen as a robot, its task's own cameras)."""
    assert main(["render", "--pretrained", name, "--seconds", "0.1",
                 "--out", str(tmp_path / "shipped.gif")]) == 0
    assert (tmp_path / "shipped.gif").stat().st_size > 0
    exported = tmp_path / f"{name}.pt"
    assert main(["export", "--pretrained", name, "--out", str(exported)]) == 0
    trained = load_trained_policy(pretrained_run_dir(name))
    robot = SimRobot(metadata(name)["task"], seed=7, env_kwargs={"time_limit_s": 1.0})
    recorder = LogRecorder(robot.policy_dt_s)
    with robot:
        ControlLoop(robot, TrainingTimePolicy(trained), realtime=False,
                    on_step=recorder).run(max_steps=6)
    replay = ReplayRobot(recorder.save(tmp_path / "log.npz"))
    stats = ControlLoop(replay, ExportedPolicy(exported), realtime=False).run()
    assert stats.steps == 6 and stats.stopped_by == "log_end"
    assert np.abs(replay.sent_commands - replay.recorded_commands).max() <= 1e-5
    # a trained policy's commands change with what it sees, so the match is not trivial
    assert np.abs(np.diff(replay.recorded_commands, axis=0)).max() > 1e-3


def test_the_demo_films_the_searched_stones_policy_then_the_student():
    demo_task = load_config(DEMO_PRESET).env.id
    searched, student = shipped_for(demo_task)  # what `piars demo` films, in order
    assert metadata(searched)["algo"] == "piars"
    assert student == "uneven_stepping_stones_student"
    assert metadata(student)["algo"] == "dagger"
