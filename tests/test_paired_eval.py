"""benchmarks/paired_eval.py: policies against a reference on the same courses, paired by
course, and a clear refusal of files that hold other courses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest


def _eval_file(path: Path, distances: list[float], successes: list[bool], seeds=None) -> Path:
    seeds = seeds or list(range(len(distances)))
    results = [{"seed": s, "distance_m": d, "success": ok}
               for s, d, ok in zip(seeds, distances, successes, strict=True)]
    path.write_text(json.dumps({"task": "piars/UnevenSteppingStones-v1", "engine": "mujoco",
                                "results": results}))
    return path


def test_differences_are_by_course_and_the_spread_is_across_policies(tmp_path, capsys,
                                                                    load_script):
    paired_eval = load_script("benchmarks/paired_eval.py")
    ref = _eval_file(tmp_path / "ref.json", [5.0, 1.0, 3.0], [True, False, False])
    a = _eval_file(tmp_path / "a.json", [4.0, 1.0, 2.0], [False, False, False])  # -2/3 m
    b = _eval_file(tmp_path / "b.json", [5.0, 2.0, 3.0], [True, True, False])  # +1/3 m
    out = tmp_path / "paired.json"
    assert paired_eval.main(["--reference", str(ref), str(a), str(b), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    first = data["policies"][0]
    assert first["distance_m_diff"][0] == pytest.approx(-2 / 3)
    assert first["success_diff"][0] == pytest.approx(-1 / 3)
    # the mean over the two policies, its standard error from their spread (not the courses')
    assert data["distance_diff_m"][0] == pytest.approx(-1 / 6)
    assert data["distance_diff_m"][1] == pytest.approx(0.5)
    assert "PAIRED n=2" in capsys.readouterr().out


def test_files_on_other_courses_are_refused_in_one_line(tmp_path, capsys, load_script):
    paired_eval = load_script("benchmarks/paired_eval.py")
    ref = _eval_file(tmp_path / "ref.json", [5.0, 1.0], [True, False])
    other = _eval_file(tmp_path / "other.json", [5.0, 1.0], [True, False], seeds=[7, 8])
    assert paired_eval.main(["--reference", str(ref), str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seeds differs" in err[0] and "other.json" in err[0]
    with pytest.raises(SystemExit, match="not a `piars eval` JSON file"):
        paired_eval.main(["--reference", str(tmp_path / "missing.json"), str(ref)])
