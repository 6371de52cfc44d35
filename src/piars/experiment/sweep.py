"""`piars sweep`: the paper's evaluation protocol, N trials with random ARS hyperparameters.

PI-ARS (Sec. IV-D) runs 30 trials per algorithm and task, each with noise_std and step_size
drawn from U[0.005, 0.05]. A sweep folder holds `sweep.json` (the draws, written before any
trial starts) and one ordinary run folder per trial, `trial-00`, `trial-01`, ... Trials run one
after another; each spreads its rollouts over the chosen backend, so a Ray cluster
(`--ray-address`) serves a sweep exactly as it serves one run. Running the same command again
resumes the sweep: finished trials are skipped and an interrupted one is resumed from its last
checkpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from piars.config import apply_overrides, load_config, parse_config, read_yaml, validate
from piars.errors import ConfigError
from piars.experiment.checkpoint import atomic_write_text
from piars.experiment.cli_flags import add_backend_flags, add_budget_flags, flag_overrides
from piars.experiment.runner import train_run_folder

SWEEP_FILE = "sweep.json"
DONE_FILE = "trial_done.json"


@dataclass(frozen=True)
class TrialDraw:
    index: int
    seed: int
    noise_std: float
    step_size: float

    def overrides(self) -> list[str]:
        return [f"seed={self.seed}", f"ars.noise_std={self.noise_std!r}",
                f"ars.step_size={self.step_size!r}"]


def draw_trials(num_trials: int, seed: int, low: float = 0.005,
                high: float = 0.05) -> list[TrialDraw]:
    """Per-trial seeds and hyperparameters, all from one generator seeded by the sweep seed."""
    if num_trials < 1:
        raise ConfigError(f"--trials must be an integer >= 1, got {num_trials}")
    if not (0.0 < low < high):
        raise ConfigError(f"--range must satisfy 0 < low < high, got [{low}, {high}]")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EE9]))
    seeds = rng.integers(0, 2**31 - 1, size=num_trials)
    noise = rng.uniform(low, high, size=num_trials)
    steps = rng.uniform(low, high, size=num_trials)
    return [TrialDraw(i, int(seeds[i]), float(noise[i]), float(steps[i]))
            for i in range(num_trials)]


def _write_sweep_file(out_dir: Path, spec: dict) -> None:
    path = out_dir / SWEEP_FILE
    if path.is_file():
        previous = json.loads(path.read_text())
        if previous != spec:
            raise ConfigError(f"--out {str(out_dir)!r} holds a different sweep ({SWEEP_FILE} "
                              "differs; allowed: the same command again, or a new folder)")
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(spec, indent=2) + "\n")


def run_sweep(preset: str | None, config_file: str | None, overrides: list[str],
              out_dir: Path, num_trials: int, seed: int) -> list[Path]:
    """Run (or continue) a sweep; returns the trial run folders."""
    draws = draw_trials(num_trials, seed)
    # Validate the base config once, before anything is written.
    load_config(preset, config_file, list(overrides))
    spec = {"preset": preset, "config": config_file, "overrides": list(overrides),
            "trials": [d.__dict__ for d in draws], "seed": seed}
    _write_sweep_file(out_dir, spec)
    run_dirs = []
    for draw in draws:
        run_dir = out_dir / f"trial-{draw.index:02d}"
        run_dirs.append(run_dir)
        if (run_dir / DONE_FILE).is_file():
            print(f"sweep: {run_dir.name} already finished", file=sys.stderr)
            continue
        resume = (run_dir / "config.yaml").is_file()
        if resume:
            # Backend flags may differ on a rerun; everything else comes from the trial folder.
            backend = [o for o in overrides if o.startswith(("backend.", "train.progress"))]
            cfg = parse_config(apply_overrides(read_yaml(run_dir / "config.yaml"), backend))
            validate(cfg)
        else:
            cfg = load_config(preset, config_file, list(overrides) + draw.overrides())
        print(f"sweep: {run_dir.name} seed={draw.seed} noise_std={draw.noise_std:.4f} "
              f"step_size={draw.step_size:.4f}" + (" (resuming)" if resume else ""),
              file=sys.stderr)
        rc = train_run_folder(cfg, run_dir, resume=resume)
        if rc != 0:
            raise KeyboardInterrupt if rc == 130 else ConfigError(
                f"trial {run_dir.name} failed with exit code {rc}")
        atomic_write_text(run_dir / DONE_FILE, json.dumps(draw.__dict__) + "\n")
    return run_dirs


def register_sweep(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep", help="N trials with noise_std and step_size drawn from U[0.005, 0.05]",
        description="The paper's protocol: one run folder per trial under --out; running the "
                    "same command again continues an interrupted sweep.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", metavar="NAME", help="a config in piars/configs")
    src.add_argument("--config", metavar="FILE", help="a YAML config file")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides")
    p.add_argument("--trials", type=int, default=30, help="number of trials (paper: 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of the per-trial draws")
    p.add_argument("--out", metavar="DIR", required=True, help="sweep folder")
    add_budget_flags(p)
    add_backend_flags(p)
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    for text in args.overrides:
        key = text.partition("=")[0]
        if key in ("seed", "ars.noise_std", "ars.step_size"):
            raise ConfigError(f"override {key!r} is drawn per trial by the sweep (allowed: any "
                              "other config field)")
    run_dirs = run_sweep(args.preset, args.config, list(args.overrides) + flag_overrides(args),
                         Path(args.out), args.trials, args.seed)
    print(f"sweep folder: {args.out}; {len(run_dirs)} trials; plot with: piars plot "
          f"{args.out}/trial-*")
    return 0
