"""A run directory belongs to one run: claimed with a lock for the run's life.

:class:`RunDirectory` checks the path (a directory that can be created or written),
takes ``<run_dir>/.lock`` (``filelock``, an OS lock the kernel drops when its process
dies, SIGKILL included) and records the holder in ``<run_dir>/.owner.json`` (pid,
start time, host, command). A second run into the directory is refused with
:class:`RunDirectoryBusy` naming the holder. An owner file left by a run that was killed
(its lock is free again) is taken over with a warning that names it, and the temporary
files of a write it left unfinished (``.<name>.*.tmp*``) are removed. A new run is refused
where a run's files already are (it would overwrite them). Released, the
owner file goes; a start that failed before training removes the directory if this
claim created it, so a bad plant or setting leaves nothing behind.

Examples
--------
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "run"
>>> with RunDirectory(path) as d:
...     other = RunDirectory(path)
...     try:
...         other.claim()
...     except RunDirectoryBusy as err:
...         print(str(err).split(":")[1].strip().startswith("another run holds it"))
True
>>> (path / OWNER_FILE).exists()
False
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import sys
import time
import warnings
from pathlib import Path

import filelock

from torchrl_pc.atomic import atomic_write_text
from torchrl_pc.validation import ValidationError

__all__ = ["RunDirectory", "RunDirectoryBusy", "LOCK_FILE", "OWNER_FILE", "RUN_FILES"]

#: The lock file (kept; it is the owner file that says whether a run holds it).
LOCK_FILE = ".lock"
#: Who holds the lock: pid, start time, host and command, as JSON.
OWNER_FILE = ".owner.json"
#: The files that make a directory a run's (a new run is refused where one exists).
RUN_FILES = ("checkpoint.pt", "summary.json")


class RunDirectoryBusy(RuntimeError):
    """Another run holds the run directory's lock."""


class RunDirectory:
    """Claim ``path`` for one run (see the module docstring); a context manager.

    Parameters
    ----------
    path : path
        The run directory (created, with its parents, if missing).
    key : str
        The setting the path came from (``run_dir``, ``resume``), named in errors.

    Raises
    ------
    ValueError
        The path is a file, or cannot be created or written.
    RunDirectoryBusy
        A live run holds the directory.
    """

    def __init__(self, path: str | Path, *, key: str = "run_dir"):
        self.path = Path(path)
        self.key = key
        self.created = False
        self._lock: filelock.BaseFileLock | None = None

    # ------------------------------------------------------------------ claim
    def claim(self, *, new_run: bool = False) -> RunDirectory:
        """Take the directory; with ``new_run`` it must not hold a run already (one of
        :data:`RUN_FILES`): a new run never overwrites another."""
        p, key = self.path, self.key
        if p.exists() and not p.is_dir():
            raise ValidationError(
                f"{key}={p}: is a file, not a directory; give a new directory or a run's own"
            )
        self.created = not p.exists()
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ValidationError(
                f"{key}={p}: cannot be created ({err.strerror or type(err).__name__}); give a "
                "directory you can write"
            ) from None
        if not os.access(p, os.W_OK | os.X_OK):
            self._remove_created()
            raise ValidationError(f"{key}={p}: is not writable; give a directory you can write")
        lock = filelock.FileLock(str(p / LOCK_FILE), timeout=0)
        try:
            lock.acquire()
        except filelock.Timeout:
            raise RunDirectoryBusy(
                f"{key}={p}: another run holds it ({_describe(self.owner())}); wait for it to "
                "end, or give another directory"
            ) from None
        except OSError as err:
            self._remove_created()
            raise ValidationError(
                f"{key}={p}: its lock cannot be taken ({err.strerror or type(err).__name__}); "
                "give a directory you can write"
            ) from None
        self._lock = lock
        held = [f for f in RUN_FILES if (p / f).exists()] if new_run else []
        if held:
            self.release()
            raise ValidationError(
                f"{key}={p}: holds a run already ({', '.join(held)}); continue it with "
                f"resume={p}, start from its networks elsewhere with init_from={p}, or give a "
                "new directory"
            )
        for partial in p.glob(".*.tmp*"):  # a write a killed run left unfinished
            if partial.is_file():
                partial.unlink()
        stale = self.owner()
        if stale is not None:
            warnings.warn(
                f"{key}={p}: taking over from a run that ended without releasing it "
                f"({_describe(stale)}; it is no longer running: killed?)",
                stacklevel=2,
            )
        owner = {
            "pid": os.getpid(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "host": socket.gethostname(),
            "command": " ".join(sys.argv),
        }
        atomic_write_text(p / OWNER_FILE, json.dumps(owner))
        return self

    def owner(self) -> dict | None:
        """The recorded holder (``pid``, ``started``, ``host``, ``command``), or None."""
        try:
            return json.loads((self.path / OWNER_FILE).read_text())
        except (OSError, ValueError):
            return None

    # ------------------------------------------------------------------ release
    def release(self, *, failed_start: bool = False) -> None:
        """Drop the claim; with ``failed_start`` also remove the directory if it was created
        by this claim (a start that failed before training leaves nothing behind)."""
        if self._lock is None:
            return
        try:
            (self.path / OWNER_FILE).unlink(missing_ok=True)
        finally:
            self._lock.release()
            self._lock = None
        if failed_start:
            self._remove_created()

    def __enter__(self) -> RunDirectory:
        return self.claim()

    def __exit__(self, *exc) -> None:
        self.release()

    def _remove_created(self) -> None:
        if self.created:
            shutil.rmtree(self.path, ignore_errors=True)
            self.created = False


def _describe(owner: dict | None) -> str:
    if owner is None:
        return "its owner is not recorded"
    return (
        f"pid {owner.get('pid')} on {owner.get('host')}, started {owner.get('started')}: "
        f"{owner.get('command')}"
    )
