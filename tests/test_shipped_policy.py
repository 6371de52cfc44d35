"""The policy shipped for uneven stepping stones is the campaign's best PI-ARS stones run, and it
does on its check courses what docs/results/campaign.json says it did when it was shipped
(`benchmarks/ship_policy.py`, which picks it with `piars.experiment.campaign.best_run`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from piars.experiment.campaign import best_run
from piars.experiment.evaluate import evaluate_run
from piars.experiment.pretrained import (
    available,
    metadata,
    package_size_bytes,
    pretrained_run_dir,
)

ROOT = Path(__file__).parents[1]
CAMPAIGN = json.loads((ROOT / "docs" / "results" / "campaign.json").read_text())
TASK = "UnevenSteppingStones"
NAME = "uneven_stepping_stones"


def test_the_shipped_policy_is_the_campaigns_best_stones_run():
    assert NAME in available()
    info = metadata(NAME)
    best = best_run(CAMPAIGN, TASK)
    assert info["source_run"] == best["run_dir"] == CAMPAIGN["shipped"][TASK]["source_run"]
    assert info["final_distance_m"] == pytest.approx(best["final_distance_m"])
    assert info["final_success_rate"] == pytest.approx(best["final_success_rate"])
    assert package_size_bytes(pretrained_run_dir(NAME)) < 5e6


def test_the_shipped_policy_repeats_its_check_courses():
    check = CAMPAIGN["shipped"][TASK]["check"]  # the first k final courses, measured when shipped
    summary = evaluate_run(pretrained_run_dir(NAME), episodes=check["episodes"],
                           seed=check["seed"], time_limit_s=check["time_limit_s"], write=False)
    # The same code on the same courses repeats the rollouts; the margin allows for a BLAS that
    # rounds differently on another CPU (one course's fall moved by about a metre).
    assert summary.distance_mean_m == pytest.approx(check["distance_mean_m"], abs=0.25)
    assert summary.success_rate == pytest.approx(check["success_rate"], abs=1.0 / check["episodes"])
