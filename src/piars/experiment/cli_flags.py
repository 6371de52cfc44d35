"""Command-line flags that `piars train`, `piars demo` and `piars sweep` share."""

from __future__ import annotations

import argparse

from piars.config import BackendConfig, TrainConfig

OVERRIDES_EPILOG = ("Any config key can be overridden as key=value, before or after the options "
                    "(e.g. train.max_wall_s=600 ars.num_directions=16 env.kwargs.engine=pybullet); "
                    "--print-config shows every key of the resolved config.")


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default in --help where it has one (not for flags off by default, nor
    for options whose default is the config's, which their help names)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default in (None, False) or action.default is argparse.SUPPRESS:
            return action.help or ""
        return super()._get_help_string(action)


def _config_default(key: str, value: object) -> str:
    shown = "none" if value is None else value
    return f"{key}; default: the config's, {shown} where it sets none"


def add_budget_flags(p: argparse.ArgumentParser) -> None:
    """The common training budgets; each stands for its train.* key and wins over the config."""
    t = TrainConfig()
    p.add_argument("--max-wall-s", type=float, metavar="S",
                   help="stop after S seconds of training ("
                        + _config_default("train.max_wall_s", t.max_wall_s) + ")")
    p.add_argument("--max-episodes", type=int, metavar="N",
                   help="stop after N training episodes ("
                        + _config_default("train.max_episodes", t.max_episodes) + ")")
    p.add_argument("--max-iterations", type=int, metavar="N",
                   help="stop after N iterations ("
                        + _config_default("train.max_iterations", t.max_iterations)
                        + "; train.max_iterations=null for no limit)")


def add_backend_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=("serial", "pool", "ray"),
                   help="where rollouts run ("
                        + _config_default("backend.name", BackendConfig().name) + ")")
    p.add_argument("--workers", type=int, metavar="N",
                   help="rollout processes (backend.workers; default: the CPU count)")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="join this Ray cluster instead of starting Ray locally")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def flag_overrides(args: argparse.Namespace) -> list[str]:
    """The config overrides the backend flags stand for."""
    out = []
    if args.backend is not None:
        out.append(f"backend.name={args.backend}")
    if args.workers is not None:
        out.append(f"backend.workers={args.workers}")
    if args.ray_address is not None:
        out.append(f"backend.ray_address={args.ray_address}")
    if args.no_progress:
        out.append("train.progress=false")
    for flag, key in (("max_wall_s", "train.max_wall_s"), ("max_episodes", "train.max_episodes"),
                      ("max_iterations", "train.max_iterations")):
        value = getattr(args, flag, None)
        if value is not None:
            out.append(f"{key}={value}")
    return out
