"""The ``piars`` command: argparse subcommands, each registered by its own module.

To add a subcommand, write ``register(subparsers)`` in your module (it adds a parser and sets
``func=<callable(args) -> int>``) and append "module:register" to `SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from piars.config import (
    apply_overrides,
    dump_config,
    load_config,
    parse_config,
    preset_descriptions,
    read_yaml,
    validate,
)
from piars.errors import ConfigError
from piars.experiment.cli_flags import (
    OVERRIDES_EPILOG,
    DefaultsHelpFormatter,
    add_backend_flags,
    add_budget_flags,
    flag_overrides,
)
from piars.experiment.pretrained import available, pretrained_run_dir, shipped_for
from piars.experiment.render import render_run
from piars.experiment.runner import RESUMABLE_PREFIXES, failed_start, train_run_folder
from piars.plugins import load_attribute

SUBCOMMANDS: list[str] = [
    "piars.cli:register_train",
    "piars.cli:register_presets",
    "piars.cli:register_demo",
    "piars.experiment.evaluate:register",
    "piars.experiment.render:register",
    "piars.experiment.export:register",
    "piars.experiment.sweep:register_sweep",
    "piars.experiment.compare:register_plot",
]

DEMO_RUN_DIR = Path("runs/demo")
DEMO_PRESET = "piars_demo"
DEMO_VIDEO_S = 8.0
# The shipped policy's video is long enough for it to cross the course (the oracle needs 29 s).
SHIPPED_VIDEO_S = 35.0


def register_train(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train", help="train a policy: PI-ARS, end-to-end ARS, ARS, SAC or PI-SAC",
        description="Train from a preset or YAML file plus key=value overrides "
                    "(e.g. ars.num_directions=16, algo=piars|ars_e2e|ars|sac|pisac), or resume "
                    "a run folder. `piars presets` lists the presets.",
        epilog=OVERRIDES_EPILOG)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", metavar="NAME",
                     help="a config in piars/configs (e.g. piars_quick; see `piars presets`)")
    src.add_argument("--config", metavar="FILE", help="a YAML config file")
    src.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides")
    p.add_argument("--run-dir", metavar="DIR",
                   help="run folder (default: runs/<preset>-<time>); must be new or empty")
    p.add_argument("--print-config", action="store_true",
                   help="print the resolved config as YAML and exit (trains nothing)")
    add_budget_flags(p)
    add_backend_flags(p)
    p.set_defaults(func=cmd_train)


def register_presets(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "presets", help="list the presets (piars train --preset NAME) with one line each",
        description="List every preset in piars/configs with its description; "
                    "`piars train --preset NAME --print-config` shows one in full.")
    p.set_defaults(func=cmd_presets)


def cmd_presets(args: argparse.Namespace) -> int:
    presets = preset_descriptions()
    width = max(len(name) for name in presets)
    for name, description in presets.items():
        print(f"{name:<{width}}  {description}")
    return 0


def register_demo(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="PI-ARS on uneven stepping stones for a few minutes, written to runs/demo/",
        description="Train PI-ARS on piars/UnevenSteppingStones-v1 for about 7 minutes (preset "
                    "piars_demo), then film the final policy; the run folder is runs/demo/ (an "
                    "older one is renamed, not deleted).",
        epilog=OVERRIDES_EPILOG)
    p.add_argument("overrides", nargs="*", metavar="key=value", help="dotted config overrides")
    add_budget_flags(p)
    add_backend_flags(p)
    p.set_defaults(func=cmd_demo)


def _check_new_run_dir(run_dir: Path) -> None:
    if failed_start(run_dir):
        return  # the failed start's config and empty metrics.csv: train_run_folder replaces them
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        raise ConfigError(f"--run-dir {str(run_dir)!r} already exists and is not empty "
                          f"(allowed: a new or empty folder, or --resume {str(run_dir)!r})")


def _default_run_dir(name: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = Path("runs") / f"{name}-{stamp}"
    n = 1
    while path.exists():
        n += 1
        path = Path("runs") / f"{name}-{stamp}-{n}"
    return path


def cmd_train(args: argparse.Namespace) -> int:
    overrides = list(args.overrides) + flag_overrides(args)
    if args.resume is not None:
        if args.run_dir is not None:
            raise ConfigError("--run-dir cannot be combined with --resume (the run folder "
                              "is RUN_DIR)")
        run_dir = Path(args.resume)
        config_path = run_dir / "config.yaml"
        if not config_path.is_file():
            raise ConfigError(f"--resume {str(run_dir)!r}: no run folder there "
                              f"({str(config_path)!r} is missing)")
        for text in overrides:
            key = text.partition("=")[0]
            if not key.startswith(RESUMABLE_PREFIXES):
                raise ConfigError(f"override {key!r} cannot change on --resume (allowed: "
                                  + ", ".join(p + "*" for p in RESUMABLE_PREFIXES) + ")")
        cfg = parse_config(apply_overrides(read_yaml(config_path), overrides))
        validate(cfg)
        if args.print_config:
            print(dump_config(cfg), end="")
            return 0
        return train_run_folder(cfg, run_dir, resume=True)

    cfg = load_config(args.preset, args.config, overrides)
    if args.print_config:
        print(dump_config(cfg), end="")
        return 0
    if args.run_dir is not None:
        run_dir = Path(args.run_dir)
        _check_new_run_dir(run_dir)
    else:
        name = args.preset or (Path(args.config).stem if args.config else cfg.env.id)
        run_dir = _default_run_dir(name.replace("/", "_"))
    return train_run_folder(cfg, run_dir, resume=False)


def cmd_demo(args: argparse.Namespace) -> int:
    cfg = load_config(DEMO_PRESET, None, list(args.overrides) + flag_overrides(args))
    run_dir = DEMO_RUN_DIR
    if run_dir.exists():
        # keep the previous demo: rename it after its last change
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(run_dir.stat().st_mtime))
        old = run_dir.with_name(f"demo-{stamp}")
        n = 1
        while old.exists():
            n += 1
            old = run_dir.with_name(f"demo-{stamp}-{n}")
        run_dir.rename(old)
        print(f"previous demo moved to {old}", file=sys.stderr)
    rc = train_run_folder(cfg, run_dir, resume=False)
    if rc == 0 and cfg.env.id.startswith("piars/"):
        video = render_run(run_dir, run_dir / "final_policy.mp4", seconds=DEMO_VIDEO_S)
        print(f"video of the final policy: {video}")
        # the policies shipped for this task (the searched one of this camera layout, or
        # else of the first; then the distilled student), each filmed on its own cameras
        names = shipped_for(cfg.env.id)
        for name in names:
            video = render_run(pretrained_run_dir(name), run_dir / f"shipped_{name}.mp4",
                               seconds=SHIPPED_VIDEO_S)
            print(f"video of the policy shipped for the task (--pretrained {name}, on its own "
                  f"cameras): {video}")
        if not names:
            print(f"no policy is shipped for {cfg.env.id} (shipped: "
                  f"{', '.join(available()) or 'none'})")
    return rc


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="piars", description="PI-ARS: vision-based quadruped locomotion learning.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for path in SUBCOMMANDS:
        load_attribute(path, "subcommand")(subparsers)
    for sub in subparsers.choices.values():
        sub.formatter_class = DefaultsHelpFormatter
    return parser


def _subcommand_parser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and name in action.choices:
            return action.choices[name]
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    # overrides may come after options (argparse stops filling a positional list at an option)
    args, rest = parser.parse_known_args(argv)
    for item in rest:
        if "=" in item and not item.startswith("-") and hasattr(args, "overrides"):
            args.overrides.append(item)
        else:
            # reported under the subcommand's usage, whose options the user was writing
            _subcommand_parser(parser, args.command).error(f"unrecognized argument: {item}")
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"piars: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("piars: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
