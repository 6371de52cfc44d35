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
