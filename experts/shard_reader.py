"""Reading the shard files of an expert dataset (gzip JSON Lines, one record per line; see
:mod:`experts.dataset_format`): checksum, bounded decompression, records named ``file:line``."""

from __future__ import annotations

import hashlib
import os
import zlib
from pathlib import Path
from typing import Any

from experts.dataset_format import MANIFEST, MAX_RECORD_BYTES, json_loads
from experts.errors import DatasetError
from experts.records import Record

__all__ = ["read_shard", "shard_is_intact"]


def shard_is_intact(path: str | os.PathLike, entry: dict[str, Any]) -> bool:
    """Whether the shard file of manifest entry ``entry`` exists in ``path`` with the recorded sha256."""
    fpath = Path(path) / entry["file"]
    return fpath.is_file() and _sha256(fpath.read_bytes()) == entry["sha256"]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_shard(path: Path, entry: dict[str, Any], verify: bool) -> list[Record]:
    """The records of the shard of manifest entry ``entry`` in dataset directory ``path``.

    :param verify: check the file's sha256 against the entry first.
    :raises DatasetError: for a missing, changed or corrupt file, or a record count other than the entry's;
        the message names the file (and line).
    """
    fpath = path / entry["file"]
    if not fpath.is_file():
        raise DatasetError(f"{fpath}: listed in {MANIFEST} but missing")
    data = fpath.read_bytes()
    if verify and _sha256(data) != entry["sha256"]:
        raise DatasetError(f"{fpath}: sha256 does not match {MANIFEST} (the file changed after it was written)")
    limit = MAX_RECORD_BYTES * (int(entry["num_records"]) + 1)
    try:
        text = _gunzip(data, limit).decode("utf-8")
    except (OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        raise DatasetError(f"{fpath}: not a readable gzip JSON Lines file: {exc}") from None
    except MemoryError:
        raise DatasetError(f"{fpath}: decompresses to more than {limit:,} bytes for {entry['num_records']} "
                           "records; the file is corrupt") from None
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{fpath}:{lineno}"
        try:
            raw = json_loads(line)
        except ValueError as exc:
            raise DatasetError(f"{fpath}: line {lineno}: {str(exc).removeprefix('line 1: ')}") from None
        if not isinstance(raw, dict):
            raise DatasetError(f"{fpath}: line {lineno}: expected a JSON object")
        out.append(Record(raw, where, text=line))
    if len(out) != entry["num_records"]:
        raise DatasetError(f"{fpath}: {len(out)} records, but {MANIFEST} says {entry['num_records']}")
    return out


def _gunzip(data: bytes, limit: int) -> bytes:
    """Decompress gzip ``data`` (one or more members), refusing (MemoryError) to produce more than ``limit``
    bytes; raises OSError/EOFError/zlib.error on corrupt data."""
    out = bytearray()
    while data:
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        chunk = d.decompress(data, limit + 1 - len(out))
        out += chunk
        if len(out) > limit or d.unconsumed_tail:
            raise MemoryError
        if not d.eof:
            raise EOFError("compressed file ended before the end-of-stream marker was reached")
        data = d.unused_data.lstrip(b"\x00")
    return bytes(out)
