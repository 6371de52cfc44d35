"""A bounded replay buffer of the trajectories that ES (ARS) rolls out, for the PI losses.

`ReplayBuffer` samples k-step sub-trajectories (PI); `TransitionReplay` adds a terminal flag
per row and samples one-step transitions from the same memory (SAC and PI-SAC).

Layout: one preallocated ring of ``capacity_steps`` rows. Row i holds an observation s_t and
the action a_t and reward r_t of the transition that leaves it; an episode of T transitions
takes T + 1 consecutive rows (modulo the capacity), its last row holding the final observation
with no action. Episodes are written whole and evicted whole, oldest first (FIFO), so the used
rows always form one contiguous arc of the ring and memory never exceeds the preallocation.

A sub-trajectory (s_t, a_t..a_{t+k-1}, r_t..r_{t+k-1}, s_{t+k}) starts at row j of an episode
with j + k <= T, so an episode has T - k + 1 valid starts; sampling draws uniformly over all
valid starts of all stored episodes (episodes weigh by their length) and never crosses an
episode boundary, because the start is chosen inside one episode.

Depth is stored compactly. ``depth_format``:
- ``"uint16_mm"`` (default): round(depth_m / depth_scale_m) in uint16 (scale 1 mm): the error
  is at most half a step (0.5 mm) for depths in [0, 65535 * scale]; values outside are
  clipped into that range and NaN becomes 0 ("missing").
- ``"float16"``: relative error at most 2^-11 (about 0.05 %, e.g. <= 2.4 mm at 5 m).
- ``"float32"``: exact.
Other keys (proprio, goal), actions and rewards are float32.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from piars.errors import ConfigError

DEPTH_FORMATS = ("uint16_mm", "float16", "float32")
_UINT16_MAX = np.iinfo(np.uint16).max


@dataclass
class ReplayConfig:
    """The replay buffer of recorded rollouts (section ``replay``)."""

    capacity_steps: int = 100_000      # stored observations; 336 MB with two 24x32 cameras
    depth_format: str = "uint16_mm"    # uint16_mm, float16 or float32
    min_valid_starts: int = 1          # PI steps wait until the buffer holds this many starts

    def validate(self) -> None:
        if int(self.capacity_steps) < 2:
            raise ConfigError(f"replay.capacity_steps: must be >= 2, got {self.capacity_steps}")
        if self.depth_format not in DEPTH_FORMATS:
            raise ConfigError(f"replay.depth_format: {self.depth_format!r}; allowed: "
                              f"{', '.join(DEPTH_FORMATS)}")
        if int(self.min_valid_starts) < 1:
            raise ConfigError(f"replay.min_valid_starts: must be >= 1, "
                              f"got {self.min_valid_starts}")


def stack_observations(observations: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """A list of per-step observation dicts -> one dict of arrays with a leading time axis."""
    if len(observations) == 0:
        raise ValueError("stack_observations: no observations")
    return {key: np.stack([np.asarray(o[key]) for o in observations])
            for key in observations[0]}


def _rows_in_order(episodes: Iterable[Sequence[int]], capacity: int) -> np.ndarray:
    """The ring rows of (episode id, first row, rows) episodes, oldest first: what a checkpoint
    stores, in this order."""
    parts = [(int(start) + np.arange(int(rows))) % capacity for _, start, rows in episodes]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


class ReplayBuffer:
    """FIFO ring of whole episodes; ``sample`` yields k-step sub-trajectories."""

    def __init__(
        self,
        capacity_steps: int,
        k: int,
        observation_shapes: Mapping[str, Sequence[int]],
        action_dim: int,
        depth_keys: Iterable[str] | None = None,
        depth_format: str = "uint16_mm",
        depth_scale_m: float = 1e-3,
    ) -> None:
        if int(k) < 1:
            raise ConfigError(f"pi.k: must be an integer >= 1, got {k}")
        if int(capacity_steps) < int(k) + 1:
            raise ConfigError(f"replay.capacity_steps: must be >= k + 1 = {int(k) + 1}, "
                              f"got {capacity_steps}")
        if depth_format not in DEPTH_FORMATS:
            raise ConfigError(f"replay.depth_format: {depth_format!r}; allowed: "
                              f"{', '.join(DEPTH_FORMATS)}")
        if not depth_scale_m > 0:
            raise ConfigError(f"replay.depth_scale_m: must be > 0, got {depth_scale_m}")
        if int(action_dim) < 1:
            raise ConfigError(f"replay action_dim: must be >= 1, got {action_dim}")
        self.capacity = int(capacity_steps)
        self.k = int(k)
        self.action_dim = int(action_dim)
        self.shapes = {key: tuple(int(s) for s in shape)
                       for key, shape in observation_shapes.items()}
        if depth_keys is None:
            depth_keys = [key for key in self.shapes if key.startswith("depth")]
        self.depth_keys = tuple(depth_keys)
        unknown = [key for key in self.depth_keys if key not in self.shapes]
        if unknown:
            raise ConfigError(f"replay.depth_keys: {unknown} not in the observation keys "
                              f"{sorted(self.shapes)}")
        self.depth_format = depth_format
        self.depth_scale_m = float(depth_scale_m)
        self._obs = {key: np.zeros((self.capacity, *shape), dtype=self._storage_dtype(key))
                     for key, shape in self.shapes.items()}
        self._actions = np.zeros((self.capacity, self.action_dim), dtype=np.float32)
        self._rewards = np.zeros(self.capacity, dtype=np.float32)
        self._episode_id = np.full(self.capacity, -1, dtype=np.int64)
        self._step = np.zeros(self.capacity, dtype=np.int64)
        # (episode id, first row, number of rows), oldest first.
        self._episodes: deque[tuple[int, int, int]] = deque()
        self._write = 0
        self._used = 0
        self._next_episode_id = 0
        # per span: (first rows, starts per episode, their cumulative sum), for sampling
        self._index_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.episodes_added = 0
        self.episodes_skipped = 0
        self.episodes_evicted = 0

    # -- storage ----------------------------------------------------------------------------
    def _storage_dtype(self, key: str) -> np.dtype:
        if key in self.depth_keys:
            return np.dtype({"uint16_mm": np.uint16, "float16": np.float16,
                             "float32": np.float32}[self.depth_format])
        return np.dtype(np.float32)

    def _encode(self, key: str, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value, dtype=np.float32)
        if key not in self.depth_keys or self.depth_format == "float32":
            return value
        if self.depth_format == "float16":
            return value.astype(np.float16)
        steps = np.nan_to_num(value / self.depth_scale_m, nan=0.0, posinf=_UINT16_MAX,
                              neginf=0.0)
        return np.clip(np.rint(steps), 0, _UINT16_MAX).astype(np.uint16)

    def _decode(self, key: str, stored: np.ndarray) -> np.ndarray:
        if key in self.depth_keys and self.depth_format == "uint16_mm":
            return stored.astype(np.float32) * np.float32(self.depth_scale_m)
        return stored.astype(np.float32, copy=False)

    # -- sizes ------------------------------------------------------------------------------
    @property
    def num_steps(self) -> int:
        """Stored rows (observations), at most ``capacity``."""
        return self._used

    @property
    def num_episodes(self) -> int:
        return len(self._episodes)

    @property
    def num_valid_starts(self) -> int:
        return sum(max(0, rows - self.k) for _, _, rows in self._episodes)

    @property
    def nbytes(self) -> int:
        """Bytes held by the preallocated arrays: constant over the buffer's life."""
        arrays = [*self._obs.values(), self._actions, self._rewards, self._episode_id, self._step]
        return int(sum(a.nbytes for a in arrays))

    def __len__(self) -> int:
        return self._used

    # -- writing ----------------------------------------------------------------------------
    def add_episode(
        self,
        observations: Mapping[str, np.ndarray],
        actions: np.ndarray,
        rewards: np.ndarray,
    ) -> int | None:
        """Store one episode: observations (T + 1, ...) per key, actions (T, A), rewards (T,).

        Returns the episode id, or None when the episode has fewer than k transitions (it has
        no valid sub-trajectory, so it is not stored). An episode longer than the capacity
        keeps its last ``capacity`` rows.
        """
        actions = np.asarray(actions, dtype=np.float32)
        rewards = np.asarray(rewards, dtype=np.float32).reshape(-1)
        transitions = rewards.shape[0]
        if actions.shape != (transitions, self.action_dim):
            raise ValueError(f"replay actions: expected ({transitions}, {self.action_dim}), "
                             f"got {actions.shape}")
        missing = [key for key in self.shapes if key not in observations]
        if missing:
            raise ValueError(f"replay observations: missing keys {missing}")
        for key, shape in self.shapes.items():
            got = np.shape(observations[key])
            if got != (transitions + 1, *shape):
                raise ValueError(f"replay observations[{key!r}]: expected "
                                 f"{(transitions + 1, *shape)} (T + 1 rows), got {got}")
        if transitions < self.k:
            self.episodes_skipped += 1
            return None
        rows = transitions + 1
        first = 0
        if rows > self.capacity:  # keep the most recent part
            first = rows - self.capacity
            rows = self.capacity
        while self._used + rows > self.capacity:
            _, start, old_rows = self._episodes.popleft()
            self._episode_id[(start + np.arange(old_rows)) % self.capacity] = -1
            self._used -= old_rows
            self.episodes_evicted += 1
        index = (self._write + np.arange(rows)) % self.capacity
        for key in self.shapes:
            self._obs[key][index] = self._encode(key, np.asarray(observations[key])[first:])
        self._actions[index[:-1]] = actions[first:]
        self._actions[index[-1]] = 0.0
        self._rewards[index[:-1]] = rewards[first:]
        self._rewards[index[-1]] = 0.0
        episode_id = self._next_episode_id
        self._episode_id[index] = episode_id
        self._step[index] = np.arange(first, first + rows)
        self._episodes.append((episode_id, self._write, rows))
        self._write = (self._write + rows) % self.capacity
        self._used += rows
        self._next_episode_id += 1
        self.episodes_added += 1
        self._index_cache = {}
        return episode_id

    # -- sampling ---------------------------------------------------------------------------
    def _draw_rows(self, batch_size: int, rng: np.random.Generator, span: int,
                   what: str) -> np.ndarray:
        """Rows of ``batch_size`` starts, uniform over every row of every stored episode that
        has `span` more rows after it in the same episode."""
        if span not in self._index_cache:
            starts = np.array([start for _, start, _ in self._episodes], dtype=np.int64)
            counts = np.array([max(0, rows - span) for _, _, rows in self._episodes],
                              dtype=np.int64)
            self._index_cache[span] = (starts, counts, np.cumsum(counts))
        starts, counts, cumulative = self._index_cache[span]
        total = int(cumulative[-1]) if cumulative.size else 0
        if total == 0:
            raise ValueError(f"replay: no {what} to sample yet (buffer empty)")
        draws = rng.integers(0, total, size=int(batch_size))
        episode = np.searchsorted(cumulative, draws, side="right")
        offset = draws - (cumulative[episode] - counts[episode])
        return (starts[episode] + offset) % self.capacity

    def sample_rows(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Rows of ``batch_size`` sub-trajectory starts, uniform over the valid starts."""
        return self._draw_rows(batch_size, rng, self.k, "sub-trajectory")

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, Any]:
        """A batch of sub-trajectories (decoded to float32):
        ``obs`` {key: (B, ...)} at t, ``actions`` (B, k, A), ``rewards`` (B, k),
        ``next_obs`` {key: (B, ...)} at t + k, ``episode_ids`` and ``start_steps`` (B,)."""
        rows = self.sample_rows(batch_size, rng)
        steps = (rows[:, None] + np.arange(self.k)[None, :]) % self.capacity
        future = (rows + self.k) % self.capacity
        return {
            "obs": {key: self._decode(key, self._obs[key][rows]) for key in self.shapes},
            "actions": self._actions[steps],
            "rewards": self._rewards[steps],
            "next_obs": {key: self._decode(key, self._obs[key][future]) for key in self.shapes},
            "episode_ids": self._episode_id[rows],
            "start_steps": self._step[rows],
        }

    # -- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The stored episodes, oldest first, as plain numpy arrays and ints.

        Only the used rows are saved (compactly, in their storage dtypes); loading rebuilds
        the ring from them, so sampling after a reload matches sampling before it.
        """
        order = _rows_in_order(self._episodes, self.capacity)
        return {
            "capacity": self.capacity,
            "k": self.k,
            "action_dim": self.action_dim,
            "depth_format": self.depth_format,
            "depth_scale_m": self.depth_scale_m,
            "depth_keys": list(self.depth_keys),
            "shapes": {key: list(shape) for key, shape in self.shapes.items()},
            "episodes": np.array([(eid, start, rows) for eid, start, rows in self._episodes],
                                 dtype=np.int64).reshape(-1, 3),
            "write": self._write,
            "next_episode_id": self._next_episode_id,
            "counters": np.array([self.episodes_added, self.episodes_skipped,
                                  self.episodes_evicted], dtype=np.int64),
            "obs": {key: self._obs[key][order] for key in self.shapes},
            "actions": self._actions[order],
            "rewards": self._rewards[order],
            "episode_id": self._episode_id[order],
            "step": self._step[order],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        layout = {
            "capacity": self.capacity, "k": self.k, "action_dim": self.action_dim,
            "depth_format": self.depth_format,
            "shapes": {key: list(shape) for key, shape in self.shapes.items()},
            "depth_keys": list(self.depth_keys),
        }
        for name, expected in layout.items():
            got = state[name]
            if name == "shapes":
                got = {key: list(shape) for key, shape in got.items()}
            elif name == "depth_keys":
                got = list(got)
            if got != expected:
                raise ConfigError(f"replay checkpoint: {name} is {got}, this buffer has "
                                  f"{expected}")
        episodes = np.asarray(state["episodes"], dtype=np.int64).reshape(-1, 3)
        order = _rows_in_order(episodes, self.capacity)
        self._episode_id[:] = -1
        for key in self.shapes:
            self._obs[key][order] = state["obs"][key]
        self._actions[order] = state["actions"]
        self._rewards[order] = state["rewards"]
        self._episode_id[order] = state["episode_id"]
        self._step[order] = state["step"]
        self._episodes = deque((int(e), int(s), int(r)) for e, s, r in episodes)
        self._used = int(episodes[:, 2].sum()) if len(episodes) else 0
        self._write = int(state["write"])
        self._next_episode_id = int(state["next_episode_id"])
        self.episodes_added, self.episodes_skipped, self.episodes_evicted = (
            int(c) for c in state["counters"])
        self.depth_scale_m = float(state["depth_scale_m"])
        self._index_cache = {}

    def _rows_of(self, per_row: np.ndarray) -> np.ndarray:
        """A subclass's per-row array, in the order `state_dict` stores the rows."""
        return per_row[_rows_in_order(self._episodes, self.capacity)]

    def _load_rows(self, per_row: np.ndarray, stored: np.ndarray,
                   state: Mapping[str, Any]) -> None:
        """Fill a subclass's per-row array from `stored` (as `_rows_of` wrote it for `state`),
        zero elsewhere."""
        episodes = np.asarray(state["episodes"], dtype=np.int64).reshape(-1, 3)
        per_row[:] = 0
        per_row[_rows_in_order(episodes, self.capacity)] = stored


class TransitionReplay(ReplayBuffer):
    """The sub-trajectory buffer plus a terminal flag per row, for one-step (SAC) transitions.

    ``sample`` (inherited) draws k-step sub-trajectories for PI; ``sample_transitions`` draws
    (s_t, a_t, r_t, s_{t+1}, terminal) uniformly over every transition stored, including the
    last one of each episode. ``terminal`` is 1 only for the last transition of an episode that
    ended by termination (not by the time limit), so truncated episodes still bootstrap from
    their final observation. Episodes shorter than k are not stored (as in the base class).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._terminal = np.zeros(self.capacity, dtype=np.float32)

    @property
    def num_transitions(self) -> int:
        return sum(rows - 1 for _, _, rows in self._episodes)

    def add_episode(self, observations: Mapping[str, np.ndarray], actions: np.ndarray,
                    rewards: np.ndarray, terminated: bool = False) -> int | None:
        episode_id = super().add_episode(observations, actions, rewards)
        if episode_id is None:
            return None
        _, start, rows = self._episodes[-1]
        index = (start + np.arange(rows)) % self.capacity
        self._terminal[index] = 0.0
        # a kept tail of an over-long episode still ends where the episode ended
        self._terminal[index[-2]] = 1.0 if terminated else 0.0
        return episode_id

    def sample_transitions(self, batch_size: int, rng: np.random.Generator) -> dict[str, Any]:
        """``obs``/``next_obs`` {key: (B, ...)}, ``actions`` (B, A), ``rewards``, ``terminal``."""
        rows = self._draw_rows(batch_size, rng, 1, "transition")
        following = (rows + 1) % self.capacity
        return {
            "obs": {key: self._decode(key, self._obs[key][rows]) for key in self.shapes},
            "actions": self._actions[rows],
            "rewards": self._rewards[rows],
            "next_obs": {key: self._decode(key, self._obs[key][following])
                         for key in self.shapes},
            "terminal": self._terminal[rows],
        }

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["terminal"] = self._rows_of(self._terminal)
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        super().load_state_dict(state)
        self._load_rows(self._terminal, state["terminal"], state)


class LabelledReplay(ReplayBuffer):
    """The episodes of teacher rollouts (DAgger): each observation with the teacher's action
    as its label (stored where the base class stores the action) and the legs lifting off
    during its step; bounded by ``capacity_steps``, oldest episodes evicted first.

    ``labelled_rows`` lists every stored observation that has a label (all but each episode's
    final one), oldest first; ``batch(rows)`` reads them. An epoch is a permutation of them.
    """

    LEGS = 4

    def __init__(self, capacity_steps: int, observation_shapes: Mapping[str, Sequence[int]],
                 action_dim: int, depth_keys: Iterable[str] | None = None,
                 depth_format: str = "uint16_mm", depth_scale_m: float = 1e-3) -> None:
        super().__init__(capacity_steps, 1, observation_shapes, action_dim, depth_keys,
                         depth_format, depth_scale_m)
        self._lifting = np.zeros((self.capacity, self.LEGS), dtype=bool)

    @property
    def num_labels(self) -> int:
        return sum(rows - 1 for _, _, rows in self._episodes)

    def add_labelled_episode(self, observations: Mapping[str, np.ndarray], labels: np.ndarray,
                             lifting: np.ndarray, rewards: np.ndarray) -> int | None:
        """observations (T + 1, ...) per key, labels (T, A), lifting (T, 4), rewards (T,)."""
        lifting = np.asarray(lifting, dtype=bool)
        transitions = np.shape(labels)[0]
        if lifting.shape != (transitions, self.LEGS):
            raise ValueError(f"replay lifting: expected ({transitions}, {self.LEGS}), got "
                             f"{lifting.shape}")
        episode_id = self.add_episode(observations, labels, rewards)
        if episode_id is None:
            return None
        _, start, rows = self._episodes[-1]
        index = (start + np.arange(rows)) % self.capacity
        self._lifting[index] = False
        # an episode longer than the capacity keeps its last rows, as the base class does
        self._lifting[index[:-1]] = lifting[transitions - (rows - 1):]
        return episode_id

    def labelled_rows(self) -> np.ndarray:
        """The rows of every labelled observation, oldest first."""
        parts = [(start + np.arange(rows - 1)) % self.capacity for _, start, rows in
                 self._episodes]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def batch(self, rows: np.ndarray) -> dict[str, Any]:
        """``obs`` {key: (B, ...)} (decoded to float32), ``labels`` (B, A), ``lifting`` (B, 4)."""
        return {"obs": {key: self._decode(key, self._obs[key][rows]) for key in self.shapes},
                "labels": self._actions[rows], "lifting": self._lifting[rows]}

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["lifting"] = self._rows_of(self._lifting)
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        super().load_state_dict(state)
        self._load_rows(self._lifting, state["lifting"], state)
