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
always names a complete checkpoint. Older checkpoints beyond ``keep`` are removed after that,
with the temporaries a killed writer left (``.ckpt_*.tmp``, ``.latest.json.*.tmp``).
Files hold no pickles (``allow_pickle=False``).

Reading checks every file before it is opened (a regular file under ``MAX_BYTES``; a
``.npz`` whose members unpack to at most ``MAX_BYTES``) and every header field (format,
step, time, ranks, tree, meta), naming the file in each message. When the latest checkpoint
is damaged, :func:`read_checkpoint` falls back to the newest intact one and says so in
``Checkpoint.note``.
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

__all__ = ["Checkpoint", "CheckpointError", "clean_temporaries", "file_name", "flatten_state",
           "latest_checkpoint", "read_checkpoint", "unflatten_state", "write_checkpoint"]

LATEST = "latest.json"
FORMAT = 1
#: the largest checkpoint file (and unpacked .npz) read; latest.json at most 1 MiB
MAX_BYTES = 64 * 2**30
MAX_LATEST_BYTES = 2**20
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
    #: set when the latest checkpoint was damaged and an older one was read: what happened
    note: str = ""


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
def file_name(step: int, rank: int, size: int) -> str:
    """The file of ``rank`` (of ``size``) in the checkpoint of ``step``."""
    return _file_name(step, rank, size)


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
    clean_temporaries(folder)


def clean_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries of checkpoint writes a killed run left (rank 0, while no rank
    writes); returns them."""
    gone = []
    folder = Path(folder)
    if not folder.is_dir():
        return gone
    for pattern in (".ckpt_*.tmp", f".{LATEST}.*.tmp"):
        for f in folder.glob(pattern):
            f.unlink(missing_ok=True)
            gone.append(f)
    return gone


def _file_problem(path: Path, limit: int) -> str | None:
    import stat
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_size > limit:
        return f"{st.st_size} bytes, more than the {limit} allowed"
    return None


def latest_checkpoint(folder: str | Path) -> dict | None:
    """The contents of ``latest.json`` (None when there is no checkpoint), checked."""
    p = Path(folder) / LATEST
    if not p.exists() and not p.is_symlink():
        return None
    problem = _file_problem(p, MAX_LATEST_BYTES)
    if problem is not None:
        raise CheckpointError(f"{p}: {problem}")
    try:
        info = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{p}: unreadable ({exc})") from None
    if not isinstance(info, dict):
        raise CheckpointError(f"{p}: unreadable (not a JSON object)")
    for key, kind in (("step", int), ("ranks", int), ("files", list)):
        if key in info and not (isinstance(info[key], kind) and not isinstance(info[key], bool)):
            raise CheckpointError(f"{p}: unreadable ({key} = {info[key]!r} is not "
                                  f"{'an integer' if kind is int else 'a list'})")
    if "step" not in info:
        raise CheckpointError(f"{p}: unreadable (no step)")
    if info["step"] < 0 or info.get("ranks", 1) < 1:
        raise CheckpointError(f"{p}: unreadable (step {info['step']}, ranks "
                              f"{info.get('ranks')})")
    if not isinstance(info.get("meta", {}), dict):
        raise CheckpointError(f"{p}: unreadable (meta is not a table)")
    return info


def _check_header(path: Path, header, comm) -> None:
    """Every field of a checkpoint file's header, the file named in each message."""
    if not isinstance(header, dict):
        raise CheckpointError(f"{path}: damaged (the header is not a table)")
    if header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: format {header.get('format')!r} (this version reads "
                              f"{FORMAT})")
    for key in ("step", "rank", "ranks"):
        v = header.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise CheckpointError(f"{path}: damaged (header {key} = {v!r}; allowed: an "
                                  "integer >= 0)")
    if header["ranks"] != comm.size or header["rank"] != comm.rank:
        raise CheckpointError(f"{path}: written by rank {header['rank']} of "
                              f"{header['ranks']}; this is rank {comm.rank} of {comm.size}")
    try:
        t = float.fromhex(header.get("time"))
    except (TypeError, ValueError):
        raise CheckpointError(f"{path}: damaged (header time = {header.get('time')!r}; "
                              "allowed: a float in hex)") from None
    if not np.isfinite(t):
        raise CheckpointError(f"{path}: damaged (header time = {t})")
    if not isinstance(header.get("meta", {}), dict):
        raise CheckpointError(f"{path}: damaged (header meta is not a table)")
    if "tree" not in header:
        raise CheckpointError(f"{path}: damaged (no state tree in the header)")


def _read_file(path: Path, comm) -> Checkpoint:
    problem = _file_problem(path, MAX_BYTES)
    if problem is not None:
        raise CheckpointError(f"{path}: {problem}")
    try:
        with zipfile.ZipFile(path) as z:
            unpacked = sum(i.file_size for i in z.infolist())
        if unpacked > MAX_BYTES:
            raise CheckpointError(f"{path}: unpacks to {unpacked} bytes, more than the "
                                  f"{MAX_BYTES} allowed")
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        header = json.loads(str(arrays.pop("__header__")))
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, RecursionError) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from None
    _check_header(path, header, comm)
    try:
        state = unflatten_state(header["tree"], arrays)
    except CheckpointError as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    except (TypeError, ValueError, AttributeError, RecursionError) as exc:
        raise CheckpointError(f"{path}: damaged state tree ({exc})") from None
    return Checkpoint(int(header["step"]), float.fromhex(header["time"]), state,
                      header.get("meta", {}), path)


def _steps_on_disk(folder: Path, size: int) -> list[int]:
    steps = set()
    if folder.is_dir():
        for f in folder.iterdir():
            m = _NAME.match(f.name)
            if m and int(m.group(3) or 1) == size:
                steps.add(int(m.group(1)))
    return sorted(steps, reverse=True)


def read_checkpoint(folder: str | Path, step: int | None = None, comm=None) -> Checkpoint:
    """This rank's part of the latest (or the given) checkpoint in ``folder``. With no
    ``step``, a damaged latest checkpoint (latest.json or a rank's file) falls back to the
    newest intact one on every rank, and ``note`` says so; an error names every file tried
    when none is intact."""
    comm = _comm(comm)
    folder = Path(folder)
    if step is not None:
        return _read_file(folder / _file_name(step, comm.rank, comm.size), comm)
    problems = []
    latest = None
    try:
        info = latest_checkpoint(folder)
        if info is None:
            problems.append(f"{folder / LATEST}: missing")
        else:
            latest = int(info["step"])
            if int(info.get("ranks", 1)) != comm.size:
                raise CheckpointError(f"{folder}: the checkpoint was written by "
                                      f"{info['ranks']} MPI rank(s); resume it with as many "
                                      f"(now {comm.size})")
    except CheckpointError as exc:
        if "MPI rank" in str(exc):
            raise
        problems.append(str(exc))
    candidates = ([latest] if latest is not None else []) + \
        [s for s in _steps_on_disk(folder, comm.size) if latest is None or s < latest]
    if not candidates and latest is None and problems == [f"{folder / LATEST}: missing"]:
        raise CheckpointError(f"{folder}: no checkpoint ({LATEST} is missing)")
    for s in candidates:
        path = folder / _file_name(s, comm.rank, comm.size)
        try:
            ck, err = _read_file(path, comm), None
        except CheckpointError as exc:
            ck, err = None, str(exc)
        errors = comm.allreduce([err] if err else [])  # every rank's (lists add up)
        if not errors:
            if s != latest or problems:
                ck.note = (f"the latest checkpoint is damaged ({'; '.join(problems)}); "
                           f"resuming from step {ck.step} (t = {ck.time:g} s), the newest "
                           "intact one")
            return ck
        problems.extend(errors)
    raise CheckpointError(f"{folder}: no intact checkpoint ({'; '.join(problems)})")
