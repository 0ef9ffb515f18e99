"""The manifest of an expert dataset directory (``manifest.json``; its fields: :mod:`experts.dataset_format`):
reading and checking it, and finding the dataset a path lies in."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from experts.dataset_format import (
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST,
    MAX_MANIFEST_BYTES,
    json_loads,
    short,
)
from experts.errors import DatasetError

__all__ = ["read_manifest", "enclosing_dataset"]

_SHARD_FILE = re.compile(r"shard-\d{5,}\.jsonl\.gz")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_FORMAT_FIELD = re.compile(rb'"format"\s*:\s*"' + re.escape(FORMAT_NAME.encode()) + rb'"')


def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed and checked ``manifest.json`` of dataset directory ``path``.

    :raises DatasetError: when the directory or manifest is missing, not UTF-8 JSON, of another format or
        version, or lacks a field.
    """
    path = Path(path)
    mpath = path / MANIFEST
    if not path.is_dir():
        raise DatasetError(f"{path}: not a dataset directory (does not exist or is not a directory)")
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: not found (is {path} a dataset directory?)")
    try:
        size = mpath.stat().st_size
        if size > MAX_MANIFEST_BYTES:
            raise DatasetError(f"{mpath}: {size:,} bytes is larger than the {MAX_MANIFEST_BYTES:,}-byte limit of "
                               "a manifest")
        m = json_loads(mpath.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{mpath}: not UTF-8 text (byte offset {exc.start})") from None
    except ValueError as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"{mpath}: {exc}") from None
    except OSError as exc:
        raise DatasetError(f"{mpath}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(m, dict):
        raise DatasetError(f"{mpath}: expected a JSON object")
    if m.get("format") != FORMAT_NAME:
        raise DatasetError(f"{mpath}: field 'format': {m.get('format')!r} is not {FORMAT_NAME!r}")
    if m.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{mpath}: field 'format_version': unsupported version {m.get('format_version')!r} "
            f"(this code reads version {FORMAT_VERSION})"
        )
    for key, typ in (("params", dict), ("shards", list), ("num_shards", int), ("complete", bool)):
        if not isinstance(m.get(key), typ):
            raise DatasetError(f"{mpath}: field {key!r}: missing or not a {typ.__name__}")
    _check_level(mpath, m["params"])
    if m["num_shards"] < 0 or isinstance(m["num_shards"], bool):
        raise DatasetError(f"{mpath}: field 'num_shards': {m['num_shards']!r} is not a non-negative integer")
    seen: set[int] = set()
    for j, s in enumerate(m["shards"]):
        if not isinstance(s, dict) or not all(k in s for k in ("index", "file", "num_records", "sha256")):
            raise DatasetError(f"{mpath}: field 'shards[{j}]': needs index, file, num_records and sha256")
        i, f, nr, sha = s["index"], s["file"], s["num_records"], s["sha256"]
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < m["num_shards"] or i in seen:
            raise DatasetError(f"{mpath}: field 'shards[{j}].index': {short(i)} is not a distinct shard index "
                               f"in [0, {m['num_shards']})")
        seen.add(i)
        if not isinstance(f, str) or not _SHARD_FILE.fullmatch(f):  # a plain name: never a path out of the dir
            raise DatasetError(f"{mpath}: field 'shards[{j}].file': {short(f)} is not a shard file name "
                               "like 'shard-00000.jsonl.gz'")
        if isinstance(nr, bool) or not isinstance(nr, int) or nr < 0:
            raise DatasetError(f"{mpath}: field 'shards[{j}].num_records': {short(nr)} is not a non-negative "
                               "integer")
        if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
            raise DatasetError(f"{mpath}: field 'shards[{j}].sha256': {short(sha)} is not a sha256 hex digest")
    return m


def _check_level(mpath: Path, params: dict[str, Any]) -> None:
    """``params.level`` and ``params.hold_budget``: absent on the flat level, ``"frames3d"`` and an int >= 0 on
    the 3D level."""
    if "level" not in params and "hold_budget" not in params:
        return
    level, budget = params.get("level"), params.get("hold_budget")
    if level != "frames3d":
        raise DatasetError(f"{mpath}: field 'params.level': {short(level)} is not 'frames3d' (a flat dataset "
                           "has no level field)")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 0:
        raise DatasetError(f"{mpath}: field 'params.hold_budget': {short(budget)} is not a non-negative integer")


def enclosing_dataset(path: str | os.PathLike) -> Path | None:
    """The expert dataset directory ``path`` is, or lies inside (the nearest such directory or ancestor
    whose ``manifest.json`` names this format in its first 4 KiB), else None. Writers use it to refuse an
    output that would land inside a dataset (:func:`agents.checkpoint.check_output_file`)."""
    p = Path(os.fspath(path)).expanduser()
    try:
        p = p.resolve(strict=False)
    except (OSError, RuntimeError):
        p = Path(os.path.abspath(p))
    for d in (p, *p.parents):
        m = d / MANIFEST
        try:
            if m.is_file():
                with open(m, "rb") as fh:
                    if _FORMAT_FIELD.search(fh.read(4096)):
                        return d
        except OSError:
            continue
    return None
