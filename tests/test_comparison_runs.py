"""The comparison scripts reuse and resume their run folders (benchmarks/piars_vs_ars.py, which
benchmarks/campaign.py drives)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from piars.config import load_config, to_dict


def _script(name: str):
    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).parents[1] / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_run_started_by_the_comparison_can_be_resumed_by_it():
    """`run_one` starts `piars train` with the settings plus a budget and the backend; the
    description in config.yaml then names those too, and must not read as another setting."""
    module = _script("piars_vs_ars")
    settings = ["seed=0", "env.id=piars/UnevenSteppingStones-v0", "ars.num_directions=16",
                "ars.top_directions=8", "ars.step_size=0.02"]
    written = to_dict(load_config("piars_quick", overrides=[
        *settings, "train.max_episodes=5000", "backend.name=serial", "train.progress=false"]))
    asked = to_dict(load_config("piars_quick", overrides=settings))
    assert written["description"] != asked["description"]
    assert module._differences(written, asked) == []
    other = to_dict(load_config("piars_quick", overrides=[*settings[:-1], "ars.step_size=0.01"]))
    assert module._differences(written, other) == ["ars.step_size=0.02 (asked 0.01)"]


def test_campaign_status_reads_progress_and_evaluations_from_the_run_folders(tmp_path, capsys):
    module = _script("campaign")
    run = tmp_path / "UnevenSteppingStones-piars_quick-s0"
    run.mkdir()
    (run / "metrics.csv").write_text(
        "iteration,episodes,eval_return_mean,eval_distance_mean_m,eval_success_rate,wall_s\n"
        "0,0,0.8,0.8,0.0,0\n1,1000,,,,1800\n2,2000,1.5,1.6,0.1,3600\n3,2500,1.2,1.3,0.0,4500\n")
    assert module.main(["--status", "--root", str(tmp_path), "--episodes", "5000"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("UnevenSteppingStones-piars_quick-s0: 2500/5000 episodes, 1.25 h, "
                          "2000 episodes/h, 1.25 h left at this pace")
    assert "eval at 2500: distance 1.30 m, success 0.00; best distance 1.60 m at 2000" in out
