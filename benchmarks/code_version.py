"""The version of the library code a cached benchmark result was computed with.

Every job cache key of the benchmarks (:func:`benchmarks._common.cached_job`, the fold caches of
:mod:`benchmarks.sequence_prediction`, the model cache of :mod:`benchmarks.feasibility_models`) holds
:func:`code_version`, so a result stored by older code is recomputed instead of reused: the package
version and a digest of the library's sources (every ``.py`` and ``.xml`` file of ``asp_gym``,
``experts`` and ``agents``: the code and the MuJoCo assets a job can import). The benchmark scripts
themselves are not in the digest: a change to a report's wording does not invalidate hours of jobs
(bump a script's own ``CACHE_VERSION`` when a job's result changes).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
from collections.abc import Iterable
from pathlib import Path

__all__ = ["LIBRARY_PACKAGES", "SOURCE_SUFFIXES", "code_version", "sources_digest"]

LIBRARY_PACKAGES = ("asp_gym", "experts", "agents")
"""The packages whose sources the digest covers."""
SOURCE_SUFFIXES = (".py", ".xml")
"""The files of those packages that decide a result (code and MuJoCo assets)."""


def sources_digest(roots: Iterable[str | Path], suffixes: Iterable[str] = SOURCE_SUFFIXES) -> str:
    """SHA-256 (first 16 hex digits) of the files under ``roots`` whose name ends with one of ``suffixes``:
    each file's path relative to its root's parent and its bytes, in sorted order, so the digest is the
    same wherever the packages are installed and changes when any file is edited, added, removed or renamed.

    :param roots: package directories.
    :param suffixes: file name endings to include.
    """
    ends = tuple(suffixes)
    h = hashlib.sha256()
    for root in sorted(Path(r).resolve() for r in roots):
        files = sorted(f for f in root.rglob("*") if f.is_file() and f.name.endswith(ends)
                       and "__pycache__" not in f.parts)
        for f in files:
            h.update(f.relative_to(root.parent).as_posix().encode("utf-8") + b"\0")
            h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@functools.cache
def code_version() -> dict[str, str]:
    """``{"asp_gym": <package version>, "sources": <digest>}`` of the installed library
    (:data:`LIBRARY_PACKAGES`; computed once per process)."""
    import asp_gym

    roots = []
    for name in LIBRARY_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            raise RuntimeError(f"code_version: package {name!r} not found")
        roots.append(next(iter(spec.submodule_search_locations)))
    return {"asp_gym": str(asp_gym.__version__), "sources": sources_digest(roots)}
