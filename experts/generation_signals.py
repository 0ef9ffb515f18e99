"""Signal handling of a dataset generation: SIGINT (Ctrl-C) and SIGTERM stop the driver between manifest
writes, and worker processes ignore SIGINT and die with their parent.

:class:`StopOnSignals` turns both signals into :class:`Stop` in the main thread (deferred while in
:meth:`StopOnSignals.critical`, so a manifest write in progress completes first);
:func:`experts.generate.generate_dataset` then stops its workers, keeps every finished shard and raises
:class:`~experts.generate.GenerationInterrupted`. :func:`init_worker` starts each pool worker.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["Stop", "StopOnSignals", "init_worker"]


class Stop(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: a ``KeyboardInterrupt`` that carries the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class StopOnSignals:
    """In the main thread, SIGINT and SIGTERM raise :class:`Stop` (deferred while in :meth:`critical`);
    the previous handlers are restored on exit. Elsewhere it does nothing."""

    def __init__(self) -> None:
        self._old: dict[int, Any] = {}
        self._critical = False
        self._pending: int | None = None

    def _handler(self, signum, frame) -> None:
        if self._critical:
            self._pending = signum
            return
        raise Stop(signum)

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    @contextlib.contextmanager
    def critical(self) -> Iterator[None]:
        """A block a signal does not interrupt: it is handled when the block ends."""
        self._critical = True
        try:
            yield
        finally:
            self._critical = False
        if self._pending is not None:
            signum, self._pending = self._pending, None
            raise Stop(signum)


def init_worker(parent: int) -> None:
    """Pool worker start: ignore Ctrl-C (the parent stops the pool) and die with the parent (Linux), so a
    killed run leaves no worker writing shards behind it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)
