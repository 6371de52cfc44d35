"""The file of an exported policy: one TorchScript module with its metadata, ``piars.json``.

`piars.experiment.export` writes it (`save_exported`); a robot reads it with `load_exported`,
which needs torch and json alone (`piars.deploy.policy.ExportedPolicy`). The module is a
`piars.nets.policy.DeployablePolicy`: ``command = module(depth_front, depth_rear, proprio[,
goal])``. The metadata holds the cameras' ranges and frame stacks, the action names and bounds,
the proprio layout and the policy rate (format ``piars-export/1``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from torch import nn

from piars.errors import ConfigError

METADATA_FILE = "piars.json"
EXPORT_FORMAT = "piars-export/1"


def save_exported(module: nn.Module, path: Path | str, metadata: dict[str, Any]) -> Path:
    """Compile `module` with TorchScript and write it to `path` with `metadata`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.jit.save(torch.jit.script(module), str(path),
                   _extra_files={METADATA_FILE: json.dumps(metadata, indent=1)})
    return path


def load_exported(path: Path | str) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """The TorchScript module and its metadata."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"exported policy {str(path)!r} does not exist")
    extra = {METADATA_FILE: ""}
    try:
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception:
        raise ConfigError(f"exported policy {str(path)!r} is not a TorchScript file") from None
    meta = json.loads(extra[METADATA_FILE]) if extra[METADATA_FILE] else {}
    return module, meta
