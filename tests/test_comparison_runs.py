"""The comparison's run folders are reused and resumed, and its reports read them
(`piars.experiment.campaign`, which benchmarks/piars_vs_ars.py and benchmarks/campaign.py run)."""

from __future__ import annotations

import pytest

from piars.config import load_config, to_dict
from piars.experiment.campaign import config_differences, markdown_report, status_lines


def test_a_run_started_by_the_comparison_can_be_resumed_by_it():
    """`run_one` starts `piars train` with the settings plus a budget and the backend; the
    description in config.yaml then names those too, and must not read as another setting."""
    settings = ["seed=0", "env.id=piars/UnevenSteppingStones-v1", "ars.num_directions=16",
                "ars.top_directions=8", "ars.step_size=0.02"]
    written = to_dict(load_config("piars_quick", overrides=[
        *settings, "train.max_episodes=5000", "backend.name=serial", "train.progress=false"]))
    asked = to_dict(load_config("piars_quick", overrides=settings))
    assert written["description"] != asked["description"]
    assert config_differences(written, asked) == []
    other = to_dict(load_config("piars_quick", overrides=[*settings[:-1], "ars.step_size=0.01"]))
    assert config_differences(written, other) == ["ars.step_size=0.02 (asked 0.01)"]


def test_campaign_status_reads_progress_and_evaluations_from_the_run_folders(tmp_path):
    run = tmp_path / "UnevenSteppingStones-piars_quick-s0"
    run.mkdir()
    (run / "metrics.csv").write_text(
        "iteration,episodes,eval_return_mean,eval_distance_mean_m,eval_success_rate,wall_s\n"
        "0,0,0.8,0.8,0.0,0\n1,1000,,,,1800\n2,2000,1.5,1.6,0.1,3600\n3,2500,1.2,1.3,0.0,4500\n")
    (line,) = status_lines(tmp_path, "UnevenSteppingStones", 5000)
    assert line.startswith("UnevenSteppingStones-piars_quick-s0: 2500/5000 episodes, 1.25 h, "
                          "2000 episodes/h, 1.25 h left at this pace")
    assert line.endswith("eval at 2500: distance 1.30 m, success 0.00; "
                         "best distance 1.60 m at 2000")
    assert status_lines(tmp_path, "IndoorNavigation", 5000) == [
        f"no runs of IndoorNavigation under {tmp_path}"]


def test_campaign_report_tables_every_run_the_references_and_the_paired_difference():

    def run(algo, seed, distance, success):
        return {"task": "T", "algo": algo, "seed": seed, "episodes": 5000, "directions": 16,
                "top": 8, "step_size": 0.02, "noise_std": 0.02, "final_distance_m": distance,
                "final_success_rate": success, "core_hours": 2.5,
                "final_termination_counts": {"roll": 10, "body_contact": 30, "fell": 10}}

    data = {"runs": [run("ars_e2e", 0, 1.0, 0.0), run("piars", 0, 1.5, 0.1),
                     run("ars_e2e", 1, 2.0, 0.0), run("piars", 1, 2.1, 0.0)],
            "paired": [{"task": "T", "distance_diff_mean": 0.3, "distance_diff_se": 0.2,
                        "success_diff_mean": 0.05, "success_diff_se": 0.05, "seeds": [0, 1]}],
            "references": {"T": {"oracle": {"final": {"distance_mean_m": 9.6,
                                                      "success_rate": 1.0}}}},
            "settings": {"T": {"final_episodes": 50}}}
    lines = markdown_report(data).splitlines()
    assert lines[0].startswith("**T**: 16 directions, top 8, step size 0.02, noise 0.02; "
                               "final policies on 50 courses")
    rows = [line for line in lines if line.startswith("| ") and "---" not in line][1:]
    # PI-ARS first; terminations from the most frequent, ties in the evaluation's order
    ends = " | body_contact 30, roll 10, fell 10 |"
    assert rows[:2] == ["| piars | 0 | 5000 | 1.500 | 0.10 | 2.50" + ends,
                        "| piars | 1 | 5000 | 2.100 | 0.00 | 2.50" + ends]
    assert rows[4] == "| oracle | | | 9.600 | 1.00 | | |"
    assert ("PI-ARS minus ARS over seeds [0, 1]: distance +0.300 +- 0.200 m (s.e.; per seed "
            "+0.500, +0.100), success rate +0.050 +- 0.050.") in lines
    data["settings"]["T"]["final_task"] = "FourStoneCourse"  # trained on T, judged elsewhere
    assert markdown_report(data).splitlines()[0].endswith(
        "final policies on 50 courses of FourStoneCourse never trained on")


def test_runs_are_on_the_tasks_newest_version_and_take_their_algorithms_overrides():
    from piars.experiment.campaign import RunSettings, run_overrides, task_env_id

    assert task_env_id("UnevenSteppingStones") == "piars/UnevenSteppingStones-v1"
    assert task_env_id("IndoorNavigation") == "piars/IndoorNavigation-v0"
    settings = RunSettings(directions=16, top=8, episodes=10, eval_every=7, eval_episodes=10,
                           env_version="v0",
                           algo_overrides=(("piars", "pi.steps_per_iteration=20"),))
    piars = run_overrides("UnevenSteppingStones", 0, settings, "piars")
    ars = run_overrides("UnevenSteppingStones", 0, settings, "ars_e2e")
    assert "env.id=piars/UnevenSteppingStones-v0" in piars
    assert "pi.steps_per_iteration=20" in piars and "pi.steps_per_iteration=20" not in ars
    load_config("piars_quick", overrides=piars)  # each a valid config of its own algorithm
    load_config("ars_e2e_quick", overrides=ars)


def test_the_privileged_reference_runs_on_the_height_scan_id_and_is_paired_with_piars():
    from piars.experiment.campaign import (
        RunSettings,
        algo_env_id,
        paired_differences,
        run_overrides,
    )

    assert algo_env_id("UnevenSteppingStones", "ars_scan") == \
        "piars/UnevenSteppingStonesHeightScan-v0"
    assert algo_env_id("UnevenSteppingStones", "ars_e2e", "v0") == \
        "piars/UnevenSteppingStones-v0"
    with pytest.raises(SystemExit, match="QuincuncialPiles has no height-scan reference id"):
        algo_env_id("QuincuncialPiles", "ars_scan")
    settings = RunSettings(directions=16, top=8, episodes=10, eval_every=7, eval_episodes=10)
    overrides = run_overrides("UnevenSteppingStones", 0, settings, "ars_scan")
    assert "env.id=piars/UnevenSteppingStonesHeightScan-v0" in overrides
    config = load_config("ars_scan_quick", overrides=overrides)
    assert (config.algo, config.policy.name) == ("ars", "head")

    def run(algo, seed, distance, success):
        return {"task": "T", "algo": algo, "seed": seed, "final_distance_m": distance,
                "final_success_rate": success}

    runs = [run("piars", 0, 1.5, 0.1), run("piars", 1, 2.1, 0.0), run("piars", 2, 1.0, 0.0),
            run("ars_e2e", 0, 1.0, 0.0), run("ars_e2e", 1, 2.0, 0.0),
            run("ars_scan", 0, 3.0, 0.2), run("ars_scan", 1, 2.0, 0.0),
            run("piars", 0, 9.0, 1.0) | {"task": "other"}]
    pairs = {p["baseline"]: p for p in paired_differences(runs, "T")}
    assert pairs["ars_e2e"]["seeds"] == [0, 1]  # only the seeds both ran
    assert pairs["ars_e2e"]["distance_diff_mean"] == pytest.approx(0.3)
    assert pairs["ars_e2e"]["distance_diff_se"] == pytest.approx(0.2)
    assert pairs["ars_scan"]["distance_diff_mean"] == pytest.approx(-0.7)
    assert pairs["ars_scan"]["success_diff_mean"] == pytest.approx(-0.05)
    assert paired_differences(runs[:3], "T") == []  # no baseline: nothing to pair
