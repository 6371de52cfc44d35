"""Building the algorithm that a config names: `make_algorithm`.

The algorithms themselves, their config sections and the common sections they ignore are the
entries of `piars.algorithm_registry`, the one registry (`register_algorithm` adds one). A
factory returns an object with the `piars.algos.interface.Algorithm` methods.
"""

from __future__ import annotations

from collections.abc import Callable

from piars.algorithm_registry import algorithm_entry
from piars.algos.interface import Algorithm
from piars.config import Config
from piars.plugins import resolve
from piars.runtime.backends import Backend

AlgorithmFactory = Callable[[Config, Backend | None], Algorithm]


def make_algorithm(config: Config, backend: Backend | None = None) -> Algorithm:
    """The algorithm object of ``config.algo``, in its initial state."""
    factory: AlgorithmFactory = resolve(algorithm_entry(config.algo).factory,
                                        f"algo={config.algo}")
    return factory(config, backend)
