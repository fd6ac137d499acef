"""An output folder that belongs to one run at a time and in which the package deletes only
what it wrote.

- **Lock** ``.lambdamuscle.lock``: created with ``O_CREAT | O_EXCL`` (atomic: of two runs
  starting together one gets it), holding the holder's pid, host and start time as JSON;
  removed when the run ends. A lock whose holder is on this host and no longer alive (a
  killed run) is stale: it is taken over, and the message says so. A lock held by a live
  process, or by another host (whose processes cannot be checked), is a :class:`FolderError`
  naming the holder.
- **Manifest** ``.lambdamuscle-files.json``: the paths (relative to the folder) of the files
  the package wrote there, rewritten atomically as files are added. ``remove_written()``
  deletes those files only (never a folder wholesale: a folder goes only when it is empty
  then, and only one the manifest names, as ``fields/.partial/``, or that held its files), so
  ``--overwrite`` keeps anything else a user put in the folder.
- ``foreign_entries()``: what is in the folder besides the lock and the manifest; a fresh run
  refuses a folder where this is not empty (unless overwriting).

All of it runs on rank 0 only; the caller broadcasts the outcome.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from pathlib import Path

from lambdamuscle.io.atomic import atomic_write_text

__all__ = ["LOCK", "MANIFEST", "FolderError", "RunFolder"]

LOCK = ".lambdamuscle.lock"
MANIFEST = ".lambdamuscle-files.json"


class FolderError(RuntimeError):
    """The output folder is in use by another run, or holds results a run would replace."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    except (OverflowError, ValueError):
        return False
    return True


class RunFolder:
    """The lock and the manifest of ``folder`` (see the module docstring)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.lock_path = self.folder / LOCK
        self.manifest_path = self.folder / MANIFEST
        self._locked = False
        self._files: set[str] = set()
        #: what acquire() noticed (a stale lock taken over), for the caller to print
        self.notes: list[str] = []

    # ---------------------------------------------------------------- lock
    def holder(self) -> dict | None:
        """The lock's contents, {} when unreadable, None when there is no lock."""
        try:
            text = self.lock_path.read_text()
        except FileNotFoundError:
            return None
        except OSError:
            return {}
        try:
            info = json.loads(text)
            return info if isinstance(info, dict) else {}
        except ValueError:
            return {}

    @staticmethod
    def describe(info: dict) -> str:
        if not info:
            return "an unknown run (the lock file is unreadable)"
        started = info.get("started")
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)) \
            if isinstance(started, int | float) else "?"
        return (f"pid {info.get('pid', '?')} on host {info.get('host', '?')} (started "
                f"{when}: {info.get('command', '?')})")

    def is_stale(self, info: dict) -> bool:
        pid = info.get("pid")
        return (info.get("host") == socket.gethostname() and isinstance(pid, int)
                and not _alive(pid))

    def acquire(self, command: str = "") -> None:
        """Take the lock (FolderError when a live run holds it)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(),
              "command": command}
        for _ in range(3):
            try:
                fd = os.open(self.lock_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                info = self.holder()
                if info is None:
                    continue  # released meanwhile
                if info and self.is_stale(info):
                    self.notes.append(f"{self.folder}: took over the lock of a run that is "
                                      f"gone ({self.describe(info)})")
                    self.lock_path.unlink(missing_ok=True)
                    continue
                raise FolderError(
                    f"{self.folder} is in use by another run: {self.describe(info)}; wait for "
                    f"it to end or choose another folder (if that run is gone, remove "
                    f"{self.lock_path})") from None
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self._locked = True
            return
        raise FolderError(f"{self.folder}: could not take the lock {self.lock_path}")

    def release(self) -> None:
        if not self._locked:
            return
        info = self.holder()
        if info and info.get("pid") == os.getpid():
            self.lock_path.unlink(missing_ok=True)
        self._locked = False

    # ---------------------------------------------------------------- manifest
    def load_manifest(self) -> set[str]:
        try:
            data = json.loads(self.manifest_path.read_text())
            files = data.get("files", []) if isinstance(data, dict) else []
        except (OSError, ValueError):
            files = []
        self._files = {f for f in files if isinstance(f, str) and self._inside(f)}
        return set(self._files)

    def _inside(self, rel: str) -> bool:
        """A relative path that stays inside the folder (no '..', not absolute)."""
        p = Path(rel)
        return not p.is_absolute() and ".." not in p.parts and rel not in ("", ".")

    def add(self, *paths: str | Path) -> None:
        """Record files (absolute, or relative to the folder) as written by the package."""
        new = set()
        for p in paths:
            folder = str(p).endswith("/")  # a folder the package made
            p = Path(p)
            if p.is_absolute():
                if not p.is_relative_to(self.folder):
                    continue
                p = p.relative_to(self.folder)
            rel = str(p) + ("/" if folder else "")
            if self._inside(rel) and rel not in self._files:
                new.add(rel)
        if new:
            self._files |= new
            self._save()

    def forget(self, *paths: str | Path) -> None:
        gone = {str(Path(p).relative_to(self.folder)) if Path(p).is_absolute()
                and Path(p).is_relative_to(self.folder) else str(p) for p in paths} & self._files
        if gone:
            self._files -= gone
            self._save()

    def _save(self) -> None:
        atomic_write_text(self.manifest_path, json.dumps({"files": sorted(self._files)},
                                                         indent=1))

    def foreign_entries(self) -> list[str]:
        """Entries of the folder other than the lock, the manifest and temporaries of
        atomic writes (sorted names)."""
        if not self.folder.is_dir():
            return []
        skip = {LOCK, MANIFEST}
        return sorted(e.name for e in self.folder.iterdir() if e.name not in skip
                      and not (e.name.startswith(f"{MANIFEST}.") and e.name.endswith(".tmp")))

    def remove_written(self) -> list[str]:
        """Delete the files of the manifest (and folders they leave empty); returns the paths
        removed. Nothing else is touched."""
        removed = []
        folders = set()
        for rel in sorted(self.load_manifest()):
            p = self.folder / rel
            if rel.endswith("/"):
                folders.add(p)
                continue
            try:
                if p.is_symlink() or p.is_file():
                    p.unlink()
                    removed.append(rel)
            except OSError:
                continue
            folders.update(q for q in p.parents if self.folder in q.parents)
        for d in sorted(folders, key=lambda q: len(q.parts), reverse=True):
            with contextlib.suppress(OSError):
                d.rmdir()  # only when empty
        self._files = set()
        self._save()
        return removed
