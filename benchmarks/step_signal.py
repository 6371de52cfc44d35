"""How much of each ARS step is signal, from runs' metrics.csv (ars, ars_e2e, piars).

    python benchmarks/step_signal.py runs/s33/a16-s0 runs/s33/a64-s0

Per run, the mean and standard error over its iterations of
- ``grad_split_cosine``: the cosine between the gradient estimates of the even and the odd
  direction pairs of one iteration, two independent estimates of the same gradient;
- ``step_cosine``: the cosine between successive parameter steps;
and the ceiling the split cosine has even with noiseless returns, n / (n + d) for n pairs per
half and d searched parameters (each half's estimate sum_k (g . delta_k) delta_k then has a
cosine of sqrt(n / (n + d)) with the gradient g). Both measured cosines are about 0 when the
steps are a random walk. One line per run:
    RESULT run=<dir> directions=<N> params=<d> iterations=<k> split_cosine=<mean> split_se=<se>
        step_cosine=<mean> step_se=<se> noiseless_ceiling=<n/(n+d)>
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from piars.experiment.checkpoint import list_checkpoints, load_checkpoint
from piars.experiment.logger import read_metrics
from piars.experiment.run_folder import read_run_config
from piars.experiment.stats import mean_stderr_scalar


def summary(run_dir: Path) -> dict[str, float]:
    rows = read_metrics(run_dir / "metrics.csv")
    cfg = read_run_config(run_dir)
    found = list_checkpoints(run_dir / "checkpoints")
    if not found:
        raise SystemExit(f"step_signal: {run_dir}: no checkpoint (the searched size comes from it)")
    params = int(np.asarray(load_checkpoint(found[-1][1])["state"]["algorithm"]["theta"]).size)
    values = {}
    for key in ("grad_split_cosine", "step_cosine"):
        column = np.array([r.get(key, math.nan) for r in rows], dtype=float)
        column = column[np.isfinite(column)]
        if column.size == 0:
            raise SystemExit(f"step_signal: {run_dir}: metrics.csv has no {key} (a run made "
                             "before the step-signal metrics)")
        values[key] = (*mean_stderr_scalar(column), int(column.size))
    half = cfg.ars.num_directions // 2
    return {"directions": cfg.ars.num_directions, "params": params,
            "iterations": values["grad_split_cosine"][2],
            "split": values["grad_split_cosine"][:2], "step": values["step_cosine"][:2],
            "ceiling": half / (half + params)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    args = parser.parse_args()
    for run_dir in args.runs:
        s = summary(run_dir)
        print(f"RESULT run={run_dir} directions={s['directions']} params={s['params']} "
              f"iterations={s['iterations']} split_cosine={s['split'][0]:+.4f} "
              f"split_se={s['split'][1]:.4f} step_cosine={s['step'][0]:+.4f} "
              f"step_se={s['step'][1]:.4f} noiseless_ceiling={s['ceiling']:.2e}", flush=True)


if __name__ == "__main__":
    main()
