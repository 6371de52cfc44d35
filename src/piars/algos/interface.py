"""What the Runner asks of an algorithm (ARS, end-to-end ARS, PI-ARS, SAC, PI-SAC).

An algorithm owns its state (networks, optimisers, normaliser, replay buffer) and runs one
training iteration at a time in two calls: `collect` (the training rollouts with the current
policy, which change none of the state a checkpoint holds) and `update` (everything that
learns from them). The Runner (`piars.experiment.runner`) owns everything around it: the loop,
the budgets, the counters, timing, the evaluation schedule, logging and checkpoints. An
interruption during `collect` loses nothing: the last complete iteration is saved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

# The learning curve's legend for ARS-style algorithms: training-episode returns, evaluations.
ARS_CURVE_LABELS = ("perturbed policies (mean +- std)", "unperturbed policy (evaluation)")


@dataclass(frozen=True)
class Counters:
    """Where the run stands when an iteration starts."""

    iteration: int   # the iteration about to run (1 for the first)
    episodes: int    # training episodes before it
    env_steps: int   # training environment steps before it


@dataclass
class IterationResult:
    """What one iteration did: the counts it adds, its metrics and any timings (seconds) the
    Runner cannot measure itself (it times `collect` as ``rollout_s``, `update` as
    ``learner_s``; an algorithm's own entries replace those)."""

    episodes: int
    env_steps: int
    metrics: dict[str, float]
    timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class EvalEpisode:
    """One evaluation episode of the unperturbed (deterministic) policy."""

    env_seed: int
    episode_return: float
    steps: int
    # The env's info["success"] at the end (course crossed, goal reached); None where the env
    # reports no success signal.
    success: bool | None = None
    # The env's info["distance_travelled_m"] at the end; None where the env reports none.
    distance_m: float | None = None


class Algorithm(Protocol):
    name: str                        # the config's ``algo``
    label: str                       # for titles: "ars V2-t", "piars"
    curve_labels: tuple[str, str]    # the legend of the learning curve

    def episodes_per_iteration(self) -> int:
        """Training episodes the next iteration adds at most (0: not known in advance)."""
        ...

    def collect(self, counters: Counters) -> Any:
        """The iteration's training rollouts with the current policy; changes no state."""
        ...

    def update(self, counters: Counters, collected: Any) -> IterationResult:
        """Learn from what `collect` returned: the state moves to ``counters.iteration``."""
        ...

    def evaluate(self, env_seeds: Sequence[int]) -> list[EvalEpisode]:
        """One episode of the current policy per environment seed; changes no state."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def start_from(self, network: dict[str, Any]) -> None:
        """Take another run's network as the initial one (``init_from``): ``network`` holds
        its ``policy`` state and, where it had one, its observation ``normalizer``. Only the
        algorithms that keep such a network (ars, ars_e2e, piars, dagger) define it."""
        ...

    def close(self) -> None: ...
