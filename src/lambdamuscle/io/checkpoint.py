"""Checkpoints: the full state of a run, written atomically, to resume it exactly.

A checkpoint holds a state tree (nested dicts, lists and tuples of NumPy arrays, numbers,
strings, booleans and None: e.g. ``SolidProblem.save_state()``, the solution array and the
state of every holder -- muscle histories and activations, displacement, velocity and
acceleration of the dynamics) and a JSON-able ``meta`` dict (step, time, next step size...).

Layout of a checkpoint folder::

    ckpt_000012.npz              one file per checkpoint (serial runs)
    ckpt_000012.rank1of2.npz     one file per MPI rank (parallel runs)
    latest.json                  {"step": 12, "time": ..., "ranks": 2, "files": [...]}

Each file is written to a temporary name in the same folder, flushed to disk and renamed
(``os.replace``: atomic on POSIX), so that a checkpoint file is either complete or absent;
``latest.json`` is replaced (atomically) only after every rank has written its file, so it
always names a complete checkpoint. Older checkpoints beyond ``keep`` are removed after that.
Files hold no pickles (``allow_pickle=False``).
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lambdamuscle.io.atomic import atomic_write, atomic_write_text

__all__ = ["Checkpoint", "CheckpointError", "flatten_state", "latest_checkpoint",
           "read_checkpoint", "unflatten_state", "write_checkpoint"]

LATEST = "latest.json"
FORMAT = 1
_NAME = re.compile(r"^ckpt_(\d+)(?:\.rank(\d+)of(\d+))?\.npz$")


class CheckpointError(ValueError):
    """A checkpoint is missing, incomplete, unreadable or from another run layout."""


@dataclass
class Checkpoint:
    step: int
    time: float
    state: object
    meta: dict
    path: Path


class _Serial:
    rank = 0
    size = 1

    def Barrier(self):  # noqa: N802  (mpi4py's name)
        pass

    def allreduce(self, value, op=None):
        return value

    def bcast(self, value, root=0):
        return value


def _comm(comm):
    return _Serial() if comm is None else comm


# ------------------------------------------------------------------------------ state trees
def flatten_state(state) -> tuple[object, dict[str, np.ndarray]]:
    """(JSON-able tree, arrays) of a state tree; arrays are stored by key."""
    arrays: dict[str, np.ndarray] = {}

    def enc(x):
        if isinstance(x, np.ndarray):
            if x.dtype == object:
                raise CheckpointError("object arrays cannot be checkpointed")
            key = f"a{len(arrays)}"
            arrays[key] = x
            return {"a": key}
        if isinstance(x, bool | np.bool_):
            return {"b": bool(x)}
        if isinstance(x, int | np.integer):
            return {"i": int(x)}
        if isinstance(x, float | np.floating):
            key = f"a{len(arrays)}"  # exact, NaN and infinity included
            arrays[key] = np.array(float(x))
            return {"f": key}
        if x is None:
            return {"n": None}
        if isinstance(x, str):
            return {"s": x}
        if isinstance(x, tuple):
            return {"t": [enc(v) for v in x]}
        if isinstance(x, list):
            return {"l": [enc(v) for v in x]}
        if isinstance(x, dict):
            if not all(isinstance(k, str) for k in x):
                raise CheckpointError("state dicts need string keys")
            return {"d": {k: enc(v) for k, v in x.items()}}
        raise CheckpointError(f"cannot checkpoint a {type(x).__name__}")

    return enc(state), arrays


def unflatten_state(tree, arrays) -> object:
    def dec(node):
        if not isinstance(node, dict) or len(node) != 1:
            raise CheckpointError("malformed state tree")
        (tag, v), = node.items()
        if tag == "a":
            return np.array(arrays[v])
        if tag == "f":
            return float(arrays[v])
        if tag in ("b", "i", "s"):
            return {"b": bool, "i": int, "s": str}[tag](v)
        if tag == "n":
            return None
        if tag == "t":
            return tuple(dec(x) for x in v)
        if tag == "l":
            return [dec(x) for x in v]
        if tag == "d":
            return {k: dec(x) for k, x in v.items()}
        raise CheckpointError(f"malformed state tree (tag {tag!r})")

    try:
        return dec(tree)
    except KeyError as exc:
        raise CheckpointError(f"missing array {exc} in the checkpoint") from None


# ------------------------------------------------------------------------------ files
def _file_name(step: int, rank: int, size: int) -> str:
    return f"ckpt_{step:06d}.npz" if size == 1 else f"ckpt_{step:06d}.rank{rank}of{size}.npz"


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    atomic_write(path, lambda f: np.savez(f, **arrays), binary=True)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_checkpoint(folder: str | Path, step: int, time: float, state, meta: dict | None = None,
                     comm=None, keep: int = 2) -> Path:
    """Write the checkpoint of ``step`` (collective on ``comm``); returns this rank's file."""
    comm = _comm(comm)
    folder = Path(folder)
    if comm.rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    tree, arrays = flatten_state(state)
    meta = dict(meta or {})
    header = {"format": FORMAT, "step": int(step), "time": float(time).hex(),
              "rank": comm.rank, "ranks": comm.size, "tree": tree, "meta": meta}
    arrays = dict(arrays)
    arrays["__header__"] = np.array(json.dumps(header))
    path = folder / _file_name(step, comm.rank, comm.size)
    _atomic_savez(path, arrays)
    _fsync_dir(folder)
    comm.Barrier()
    if comm.rank == 0:
        files = [_file_name(step, r, comm.size) for r in range(comm.size)]
        atomic_write_text(folder / LATEST, json.dumps(
            {"format": FORMAT, "step": int(step), "time": float(time), "time_hex":
             float(time).hex(), "ranks": comm.size, "files": files, "meta": meta}, indent=1))
        _fsync_dir(folder)
        _prune(folder, keep)
    comm.Barrier()
    return path


def _prune(folder: Path, keep: int) -> None:
    steps = sorted({int(m.group(1)) for f in folder.iterdir()
                    if (m := _NAME.match(f.name))})
    for s in steps[: max(len(steps) - keep, 0)]:
        for f in folder.glob(f"ckpt_{s:06d}*.npz"):
            f.unlink(missing_ok=True)
    for f in folder.glob(".ckpt_*.tmp"):  # left by a run killed while writing
        f.unlink(missing_ok=True)


def latest_checkpoint(folder: str | Path) -> dict | None:
    """The contents of ``latest.json`` (None when there is no checkpoint)."""
    p = Path(folder) / LATEST
    if not p.is_file():
        return None
    try:
        info = json.loads(p.read_text())
        int(info["step"])
        return info
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{p}: unreadable ({exc})") from None


def read_checkpoint(folder: str | Path, step: int | None = None, comm=None) -> Checkpoint:
    """This rank's part of the latest (or the given) checkpoint in ``folder``."""
    comm = _comm(comm)
    folder = Path(folder)
    if step is None:
        info = latest_checkpoint(folder)
        if info is None:
            raise CheckpointError(f"{folder}: no checkpoint ({LATEST} is missing)")
        step = int(info["step"])
        if int(info.get("ranks", 1)) != comm.size:
            raise CheckpointError(f"{folder}: the checkpoint was written by {info['ranks']} "
                                  f"MPI rank(s); resume it with as many (now {comm.size})")
    path = folder / _file_name(step, comm.rank, comm.size)
    if not path.is_file():
        raise CheckpointError(f"{path}: missing (checkpoint of step {step} for rank "
                              f"{comm.rank} of {comm.size})")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        header = json.loads(str(arrays.pop("__header__")))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from None
    if header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: format {header.get('format')} (this version reads "
                              f"{FORMAT})")
    if header["ranks"] != comm.size or header["rank"] != comm.rank:
        raise CheckpointError(f"{path}: written by rank {header['rank']} of "
                              f"{header['ranks']}; this is rank {comm.rank} of {comm.size}")
    state = unflatten_state(header["tree"], arrays)
    return Checkpoint(int(header["step"]), float.fromhex(header["time"]), state,
                      header.get("meta", {}), path)
