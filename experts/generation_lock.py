"""The exclusive generation lock of a dataset directory (``.generate.lock``).

A run of :func:`experts.generate.generate_dataset` holds an ``flock`` on a file that records the owner's
pid, host, start time and command, from before it reads the manifest until it returns, so a second run
into the same directory -- with other parameters, or the same ones with ``resume`` -- fails at once with
:class:`~experts.errors.DatasetLockedError` naming the owner, instead of interleaving shards. The kernel
releases the lock when its owner dies, so a lock file left by a killed run is stale: the next run detects
that, says so (a ``RuntimeWarning`` naming the dead owner) and takes it over; a lock file written on
another host is never taken over (the message names it, to be removed by hand). POSIX only.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from experts.errors import DatasetLockedError

__all__ = ["DirectoryLock", "LOCK_FILE"]

LOCK_FILE = ".generate.lock"
"""File name of the generation lock inside a dataset directory (present only while a run holds it, or
left by a run that was killed)."""


def _process_start(pid: int) -> str | None:
    """An identifier of when process ``pid`` started (Linux: /proc start time), to tell a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _describe_owner(owner: dict[str, Any]) -> str:
    bits = [f"pid {owner.get('pid', '?')} on host {owner.get('host', '?')!r}"]
    if owner.get("started"):
        bits.append(f"since {owner['started']}")
    if owner.get("command"):
        bits.append(f"running {owner['command']!r}")
    return ", ".join(bits)


class DirectoryLock:
    """The exclusive generation lock of a dataset directory (see the module docstring). POSIX only."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / LOCK_FILE
        self._fd: int | None = None

    @staticmethod
    def _read(fd: int) -> dict[str, Any]:
        try:
            data = os.pread(fd, 4096, 0)
            owner = json.loads(data.decode("utf-8")) if data.strip() else {}
        except (OSError, ValueError):
            return {"pid": "?", "host": "?", "note": "unreadable lock file"}
        return owner if isinstance(owner, dict) else {}

    def _busy(self, owner: dict[str, Any]) -> DatasetLockedError:
        return DatasetLockedError(f"{self.path.parent}: another generation is writing this dataset "
                                  f"({_describe_owner(owner)}); wait for it to finish, or generate into another "
                                  "directory")

    def busy_error(self) -> DatasetLockedError | None:
        """The error to raise if another process holds the lock now (checked without writing), else None."""
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return self._busy(self._read(fd))
        finally:
            os.close(fd)
        return None

    def acquire(self) -> None:
        import fcntl

        me = socket.gethostname()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise DatasetLockedError(f"{self.path}: cannot create the generation lock ({exc.strerror or exc}); "
                                         "is the dataset directory writable?") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                owner = self._read(fd)
                os.close(fd)
                raise self._busy(owner) from None
            try:  # the last owner may have removed the file between our open() and flock(): retry then
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = self._read(fd)
        if previous and previous.get("host") not in (None, me):
            os.close(fd)
            raise DatasetLockedError(
                f"{self.path}: lock file of {_describe_owner(previous)}, written on another host, whether that "
                f"run still goes on cannot be checked from {me!r}; if it does not, remove {self.path} and rerun")
        if previous:
            warnings.warn(f"{self.path}: took over a stale lock of {_describe_owner(previous)}: that process "
                          "ended without releasing it (killed?); the shards it had not finished are regenerated",
                          RuntimeWarning, stacklevel=3)
        pid = os.getpid()
        owner = {"pid": pid, "host": me, "process_start": _process_start(pid),
                 "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                 "command": " ".join(sys.argv) if sys.argv and sys.argv[0] else "python"}
        data = (json.dumps(owner) + "\n").encode("utf-8")
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still holding it, so no one locks a removed file
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
