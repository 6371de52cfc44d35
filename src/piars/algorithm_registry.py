"""The one registry of the algorithms `piars train` knows: name -> `AlgorithmEntry`.

An entry names its factory (config, backend) -> algorithm object, the config sections the
algorithm reads beyond the common ones (section name -> dataclass, each beside the algorithm's
code) and the common sections it never reads. The built-in entries name their code as
"module:attribute" strings (`piars.plugins`), so that the config loader, which sits below the
algorithms, reads them without importing the algorithms. Adding an algorithm is one
`register_algorithm` call; `piars.algos.registry.make_algorithm` builds one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from piars.errors import ConfigError
from piars.plugins import resolve


@dataclass(frozen=True)
class AlgorithmEntry:
    factory: Any                                   # a callable or "module:attribute"
    # section name -> dataclass or "module:Dataclass", read from the config's own section
    sections: Mapping[str, Any] = field(default_factory=dict)
    # common sections it never reads: its dumped config (config.yaml, --print-config) leaves
    # them out, and its presets must not set them (SAC steps one env in the learner)
    ignored_sections: tuple[str, ...] = ()


_PI = "piars.algos.pi:PIConfig"
_REPLAY = "piars.runtime.replay:ReplayConfig"
_SAC = "piars.algos.sac:SACConfig"

ALGORITHMS: dict[str, AlgorithmEntry] = {
    "ars": AlgorithmEntry("piars.algos.ars_algorithm:make_ars"),
    "ars_e2e": AlgorithmEntry("piars.algos.ars_algorithm:make_end_to_end_ars"),
    "piars": AlgorithmEntry("piars.algos.piars:make_piars", {"pi": _PI, "replay": _REPLAY}),
    "sac": AlgorithmEntry("piars.algos.sac_algorithm:make_sac", {"sac": _SAC, "replay": _REPLAY},
                          ("ars", "backend")),
    "pisac": AlgorithmEntry("piars.algos.sac_algorithm:make_pisac",
                            {"sac": _SAC, "replay": _REPLAY, "pi": _PI}, ("ars", "backend")),
    "dagger": AlgorithmEntry("piars.algos.dagger:make_dagger",
                             {"dagger": "piars.algos.dagger:DAggerConfig"}, ("ars",)),
}


def register_algorithm(name: str, factory: Any, sections: Mapping[str, Any] | None = None,
                       ignored_sections: Sequence[str] = ()) -> None:
    """`factory` (or "module:attribute") builds it; `sections`: name -> dataclass (or
    "module:Dataclass") of the config sections it reads; `ignored_sections`: the common
    sections it never reads."""
    ALGORITHMS[name] = AlgorithmEntry(factory, dict(sections or {}), tuple(ignored_sections))


def unregister_algorithm(name: str) -> None:
    ALGORITHMS.pop(name, None)


def algorithm_entry(algo: str) -> AlgorithmEntry:
    entry = ALGORITHMS.get(algo)
    if entry is None:
        raise ConfigError(f"algo={algo!r} is unknown (allowed: {', '.join(ALGORITHMS)})")
    return entry


def algorithm_sections(algo: str) -> dict[str, type]:
    """The dataclass of each section `algo` reads beyond the common ones."""
    return {name: resolve(cls, f"config section {name!r} of algo={algo}")
            for name, cls in algorithm_entry(algo).sections.items()}


def ignored_sections(algo: str) -> tuple[str, ...]:
    """The common sections `algo` never reads; none for an algorithm not registered here."""
    entry = ALGORITHMS.get(algo)
    return entry.ignored_sections if entry is not None else ()
