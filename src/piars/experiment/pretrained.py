"""Policies shipped inside the package: `piars render --pretrained NAME`, `piars eval
--pretrained NAME`.

A shipped policy is a minimal run folder under ``piars/pretrained/NAME``: its ``config.yaml``, one
checkpoint that keeps only what `piars.experiment.run_folder.load_trained_policy` reads (the
network's weights and the ARS observation normaliser; no optimiser, replay buffer or PI
networks) and a ``policy.json`` that says where it came from and how it was measured. So a
shipped policy loads, acts and evaluates exactly as the run it was taken from.

    python -m piars.experiment.pretrained RUN_DIR NAME [--info JSON]   # package a run's policy
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import yaml

from piars.errors import CheckpointError, ConfigError
from piars.experiment.checkpoint import list_checkpoints, load_checkpoint, save_checkpoint

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"  # package data
# What load_trained_policy reads from a checkpoint's algorithm state.
KEPT_STATE = ("policy", "normalizer")


def pretrained_name(env_id: str) -> str:
    """The name a policy for `env_id` ships under: piars/UnevenSteppingStones-v0 ->
    uneven_stepping_stones, and a later version keeps its number (-v1 ->
    uneven_stepping_stones_v1), so that policies of two camera layouts never share a name."""
    stem, _, version = env_id.split("/")[-1].rpartition("-v")
    if not stem:
        stem, version = version, "0"
    name = "".join(f"_{c.lower()}" if c.isupper() else c for c in stem).lstrip("_")
    return name if version == "0" else f"{name}_v{version}"


def shipped_for(env_id: str, root: Path | None = None) -> list[str]:
    """The shipped policies `piars demo` films for `env_id`, in order: the searched (PI-ARS)
    policy of its camera layout, or else of the task's first layout (``-v0``), then the
    task's distilled student (``<task>_student``, docs/DAGGER.md), where they are shipped."""
    names = available(root)
    first_layout = pretrained_name(env_id.rsplit("-v", 1)[0] + "-v0")
    searched = [n for n in (pretrained_name(env_id), first_layout) if n in names]
    student = first_layout + "_student"
    return searched[:1] + ([student] if student in names else [])


def available(root: Path | None = None) -> list[str]:
    """Names of the shipped policies (under `root`, default the package's)."""
    root = PRETRAINED_DIR if root is None else root
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / "config.yaml").is_file())


def pretrained_run_dir(name: str, root: Path | None = None) -> Path:
    """The run folder of a shipped policy; ConfigError naming the shipped ones otherwise."""
    root = PRETRAINED_DIR if root is None else root
    names = available(root)
    if name not in names:
        raise ConfigError(f"--pretrained {name!r}: no such shipped policy "
                          f"(allowed: {', '.join(names) or 'none shipped'})")
    return root / name


def resolve_run_dir(run_dir: str | None, pretrained: str | None) -> tuple[Path, bool]:
    """(the run folder, whether it is a shipped policy) from a command's RUN_DIR or
    ``--pretrained NAME``; exactly one of them must be given."""
    if (run_dir is None) == (pretrained is None):
        raise ConfigError("RUN_DIR or --pretrained NAME: give exactly one "
                          f"(shipped: {', '.join(available()) or 'none'})")
    if pretrained is not None:
        return pretrained_run_dir(pretrained), True
    return Path(run_dir), False


def metadata(name: str, root: Path | None = None) -> dict[str, Any]:
    """The shipped policy's ``policy.json``: its source run and measured figures."""
    return json.loads((pretrained_run_dir(name, root) / "policy.json").read_text())


def package_size_bytes(package_dir: Path) -> int:
    """The bytes a shipped policy adds to the package (all its files)."""
    return sum(f.stat().st_size for f in Path(package_dir).rglob("*") if f.is_file())


def package_policy(run_dir: Path | str, name: str, root: Path | None = None,
                   info: dict[str, Any] | None = None, description: str | None = None) -> Path:
    """Copy RUN_DIR's latest policy into ``root/name`` (default root: the package's),
    replacing what was there. `description`, if given, replaces the config's (a run's
    description is its preset's, which says nothing of the run's own budget)."""
    root = PRETRAINED_DIR if root is None else root
    run_dir = Path(run_dir)
    if not name.replace("_", "").isalnum():
        raise ConfigError(f"NAME {name!r}: letters, digits and underscores only")
    found = list_checkpoints(run_dir / "checkpoints")
    if not (run_dir / "config.yaml").is_file() or not found:
        raise CheckpointError(f"RUN_DIR {str(run_dir)!r}: needs config.yaml and a checkpoint")
    iteration, path = found[-1]
    payload = load_checkpoint(path)
    state = payload["state"]["algorithm"]
    if "policy" not in state:
        raise CheckpointError(f"checkpoint {str(path)!r}: algo={payload['algo']} keeps no "
                              "searched policy (allowed: ars, ars_e2e, piars, dagger)")
    dest = root / name
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    if description is None:
        shutil.copyfile(run_dir / "config.yaml", dest / "config.yaml")
    else:
        config = yaml.safe_load((run_dir / "config.yaml").read_text())
        config["description"] = description
        (dest / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    slim = {"algorithm": {key: state[key] for key in KEPT_STATE if key in state}}
    save_checkpoint(dest / "checkpoints", iteration, slim, payload["algo"], keep=1)
    record = {"name": name, "source_run": run_dir.name, "iteration": iteration,
              "algo": payload["algo"], **(info or {})}
    (dest / "policy.json").write_text(json.dumps(record, indent=1) + "\n")
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Package a run's latest policy into piars.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("name", metavar="NAME")
    p.add_argument("--info", default="{}", help="JSON object added to policy.json")
    args = p.parse_args(argv)
    dest = package_policy(args.run_dir, args.name, info=json.loads(args.info))
    print(f"{dest}: {package_size_bytes(dest) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
