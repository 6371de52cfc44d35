"""The algorithms `piars train` knows: name -> trainer class and extra config sections.

Entries are "module:attribute" strings, imported only when used, so adding an algorithm is one
line here (or a `register_algorithm` call) and costs nothing for the others.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from piars.errors import ConfigError


@dataclass(frozen=True)
class AlgorithmEntry:
    trainer: str                                   # "module:Class", a Trainer subclass
    sections: dict[str, str] = field(default_factory=dict)  # section -> "module:Dataclass"


ALGORITHMS: dict[str, AlgorithmEntry] = {
    "ars": AlgorithmEntry("piars.algos.ars_trainer:ARSTrainer"),
    "piars": AlgorithmEntry("piars.algos.piars:PIARSTrainer",
                            {"pi": "piars.algos.pi:PIConfig",
                             "replay": "piars.algos.piars:ReplayConfig"}),
    "ars_e2e": AlgorithmEntry("piars.algos.piars:EndToEndARSTrainer"),
    "sac": AlgorithmEntry("piars.algos.sac_trainer:SACTrainer",
                          {"sac": "piars.algos.sac:SACConfig",
                           "replay": "piars.algos.piars:ReplayConfig"}),
    "pisac": AlgorithmEntry("piars.algos.sac_trainer:PISACTrainer",
                            {"sac": "piars.algos.sac:SACConfig",
                             "replay": "piars.algos.piars:ReplayConfig",
                             "pi": "piars.algos.pi:PIConfig"}),
}


def register_algorithm(name: str, trainer: str, sections: dict[str, str] | None = None) -> None:
    ALGORITHMS[name] = AlgorithmEntry(trainer, dict(sections or {}))


def _load(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


def algorithm_sections(name: str) -> dict[str, type]:
    entry = ALGORITHMS.get(name)
    if entry is None:
        raise ConfigError(f"algo={name!r} is unknown (allowed: {', '.join(ALGORITHMS)})")
    return {section: _load(path) for section, path in entry.sections.items()}


def trainer_class(name: str) -> type:
    entry = ALGORITHMS.get(name)
    if entry is None:
        raise ConfigError(f"algo={name!r} is unknown (allowed: {', '.join(ALGORITHMS)})")
    return _load(entry.trainer)
