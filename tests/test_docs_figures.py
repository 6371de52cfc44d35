"""The cluster guide's sizing is the benchmark's output, not prose: its table is recomputed from
the measurement line printed beside it by the function that prints it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEASURED = re.compile(r"CPU time: (?P<step>[\d.]+) ms per step .*reset (?P<reset>[\d.]+) s .*"
                      r", (?P<steps>\d+) steps per full episode, (?P<dirs>\d+) directions")


def test_the_cluster_sizing_table_is_the_benchmark_s_arithmetic_on_its_printed_measurement(
        load_script):
    text = (ROOT / "docs" / "CLUSTER.md").read_text()
    match = MEASURED.search(text)
    assert match, "docs/CLUSTER.md lost the figure-5 output line of benchmarks/scaling.py"
    scaling = load_script("benchmarks/scaling.py")
    table = scaling.sizing_table(float(match["step"]), float(match["reset"]),
                                 int(match["steps"]), int(match["dirs"]))
    assert table in text, "docs/CLUSTER.md's sizing table is not what the benchmark prints"
    # BENCHMARKS.md quotes the same run: its core-hours are the table's
    benchmarks = (ROOT / "docs" / "BENCHMARKS.md").read_text()
    episode_s = float(match["reset"]) + int(match["steps"]) * float(match["step"]) / 1000
    for row in (f"| {2 * int(match['dirs']) * episode_s / 3600:.2f} |",
                f"| 2,000,000 | {2_000_000 * episode_s / 3600:,.0f} |",
                f"| 8,192,000 | {8_192_000 * episode_s / 3600:,.0f} |"):
        assert row in benchmarks, row
