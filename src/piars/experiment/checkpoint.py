"""Atomic checkpoints in ``RUN_DIR/checkpoints/``: temp file, fsync, ``os.replace``, keep last k.

An algorithm's large state (the replay buffer, `SIDE_KEYS`) is not repeated in every kept
checkpoint: it goes to one file beside them, ``replay_<iteration>.pt``, written with each new
checkpoint (before it, so a crash between the two leaves the previous pair whole) and the
older one removed after it. Resuming reads the newest checkpoint and its replay file, so a
resumed run repeats an uninterrupted one exactly; an older checkpoint still gives its policy
(eval, export), not a resume. Checkpoints of format 1 (the buffer inside) still load.
"""

from __future__ import annotations

import io
import os
import pickle
import re
import tempfile
from pathlib import Path
from typing import Any

import torch

from piars.errors import CheckpointError

FORMAT = "piars-checkpoint/2"
READABLE_FORMATS = (FORMAT, "piars-checkpoint/1")  # 1: the replay buffer inside each one
SIDE_FORMAT = "piars-replay/1"
# Entries of the algorithm's state kept in the one side file instead of every checkpoint.
SIDE_KEYS = ("replay",)
_NAME = re.compile(r"^ckpt_(\d{8})\.pt$")
_SIDE_NAME = re.compile(r"^replay_(\d{8})\.pt$")


def checkpoint_path(directory: Path, iteration: int) -> Path:
    return Path(directory) / f"ckpt_{iteration:08d}.pt"


def side_path(directory: Path, iteration: int) -> Path:
    """The replay file that goes with the checkpoint of `iteration`."""
    return Path(directory) / f"replay_{iteration:08d}.pt"


def _file_mode() -> int:
    """The mode open() gives a new file (0666 less the umask); mkstemp's is always 0600."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that a crash leaves either the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _file_mode())  # as the run folder's other files, not 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)  # make the rename itself durable
    finally:
        os.close(dir_fd)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def list_checkpoints(directory: Path) -> list[tuple[int, Path]]:
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for p in directory.iterdir():
        m = _NAME.match(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def _list_side_files(directory: Path) -> list[tuple[int, Path]]:
    directory = Path(directory)
    if not directory.is_dir():
        return []
    return sorted((int(m.group(1)), p) for p in directory.iterdir()
                  if (m := _SIDE_NAME.match(p.name)))


def _serialise(payload: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    torch.save(payload, buf, pickle_protocol=pickle.HIGHEST_PROTOCOL)
    return buf.getvalue()


def save_checkpoint(directory: Path, iteration: int, state: dict[str, Any], algo: str,
                    keep: int = 3) -> Path:
    """Write the checkpoint of `iteration` (and its replay file), keep the last `keep`."""
    algorithm = state.get("algorithm")
    side: dict[str, Any] = {}
    if isinstance(algorithm, dict) and any(key in algorithm for key in SIDE_KEYS):
        side = {key: algorithm[key] for key in SIDE_KEYS if key in algorithm}
        state = {**state, "algorithm": {k: v for k, v in algorithm.items() if k not in side}}
        atomic_write_bytes(side_path(directory, iteration), _serialise(
            {"format": SIDE_FORMAT, "iteration": iteration, "state": side}))
    path = checkpoint_path(directory, iteration)
    atomic_write_bytes(path, _serialise({"format": FORMAT, "algo": algo, "iteration": iteration,
                                         "state": state, "side": sorted(side)}))
    for _, old in list_checkpoints(directory)[:-keep]:
        old.unlink(missing_ok=True)
    for it, old in _list_side_files(directory):
        if it != iteration and side:  # the newest checkpoint's replay file is the one kept
            old.unlink(missing_ok=True)
    return path


def _read(path: Path, what: str) -> Any:
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception:
        raise CheckpointError(f"{what} {str(path)!r} is corrupt (cannot be read)") from None


def load_checkpoint(path: Path, algo: str | None = None, side: bool = False) -> dict[str, Any]:
    """The saved payload: {"iteration", "algo", "state"}; CheckpointError when unusable.

    ``side``: with the replay buffer from its file beside the checkpoint (what a resume needs;
    eval and export need the policy only and skip reading it).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    payload = _read(path, "checkpoint")
    if not isinstance(payload, dict) or payload.get("format") not in READABLE_FORMATS:
        raise CheckpointError(f"checkpoint {str(path)!r} is not a piars checkpoint "
                              f"(allowed formats: {', '.join(READABLE_FORMATS)})")
    if algo is not None and payload.get("algo") != algo:
        raise CheckpointError(f"checkpoint {str(path)!r} was written by algo="
                              f"{payload.get('algo')!r}, not algo={algo!r}")
    keys = payload.get("side") or []
    if side and keys:
        replay = side_path(path.parent, int(payload["iteration"]))
        if not replay.is_file():
            newest = _list_side_files(path.parent)
            held = f"replay_{newest[-1][0]:08d}.pt" if newest else "none"
            raise CheckpointError(f"checkpoint {str(path)!r}: its replay buffer "
                                  f"{replay.name!r} is missing (the folder keeps the newest "
                                  f"checkpoint's only; there: {held}), so it cannot be resumed")
        data = _read(replay, "replay file")
        if (not isinstance(data, dict) or data.get("format") != SIDE_FORMAT
                or data.get("iteration") != payload["iteration"]):
            raise CheckpointError(f"replay file {str(replay)!r} does not belong to checkpoint "
                                  f"{str(path)!r}")
        payload["state"]["algorithm"].update(data["state"])
    return payload


def latest_checkpoint(run_dir: Path) -> Path:
    directory = Path(run_dir) / "checkpoints"
    found = list_checkpoints(directory)
    if not found:
        raise CheckpointError(f"--resume {str(run_dir)!r}: no checkpoint in {str(directory)!r}")
    return found[-1][1]
