"""Files that a benchmark's jobs share (trained models), cached under the rule of the job cache.

A job's result is cached in ``<out>/jobs/<name>.json`` as ``{"key": ..., "result": ...}``
(:func:`benchmarks._common.cached_job`). A model that several jobs need is cached the same way: the file
``<out>/models/<name><suffix>`` and, next to it, ``<out>/models/<name>.json`` holding
``{"key": ..., "result": {"file": ..., "seconds": ...}}`` in that format, with the key of
:func:`benchmarks._common.job_key` (the settings and the library's code version). The file is reused
when the record's key matches, else rebuilt, so a model of other settings or older code is never reused.
Unlike a job, a model is built whenever a job needs it, whatever ``--only`` selects.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from benchmarks import _common as C

__all__ = ["cached_file"]

T = TypeVar("T")


def cached_file(out: str | Path, name: str, key: dict, make: Callable[[Path], T], load: Callable[[Path], T],
                suffix: str = ".pt") -> T:
    """The object stored in ``<out>/models/<name><suffix>``: loaded when its record holds ``key``, else
    built by ``make(path)``, which writes the file (atomically) and returns the object; the record is
    written after the file, so a killed run leaves no record of a file it did not finish.

    :param out: the benchmark's ``--out`` directory.
    :param name: the file's path under ``<out>/models/``, without suffix (e.g. ``train5/relational``).
    :param key: the settings the file depends on (JSON-able).
    :param make: builds the object, writes it to the given path and returns it.
    :param load: reads the file.
    :param suffix: the file's suffix.
    """
    base = Path(out) / "models"
    path, record = base / f"{name}{suffix}", base / f"{name}.json"
    want = C.job_key(key)
    stored = C.read_json(record)
    if stored is not None and stored.get("key") == want and path.is_file():
        return load(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    made = make(path)
    C.write_json_atomic(record, {"key": want, "result": {"file": path.name, "seconds": time.perf_counter() - t0}})
    return made
