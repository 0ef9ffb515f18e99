"""Content hashes of suite splits: what :func:`experts.load_suite` checks a cached split against.

A split's hash is over its assemblies and labels, not over the gzip bytes of its shards (gzip headers and
compression levels may differ between zlib builds while the records are the same):

* the **canonical line** of a record is its stored JSON object (:meth:`Record.to_json
  <experts.dataset.Record.to_json>`: index, size, labels, assembly, validity table) dumped with sorted
  keys, no spaces and ASCII escapes;
* the **content hash** of records is the sha256 of their canonical lines, each followed by ``"\\n"``,
  in index order;
* the **assembly hash** of a record is the sha256 of the canonical JSON of its ``assembly`` object alone
  (the part geometry and poses, without labels or index); two splits are disjoint when no assembly hash
  occurs in both.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from typing import Any

from experts.records import Record

__all__ = ["canonical_json", "content_hash", "assembly_hash"]


def canonical_json(obj: Any) -> str:
    """``obj`` as canonical JSON: sorted keys, no spaces, ASCII only."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def content_hash(records: Iterable[Record]) -> str:
    """The sha256 (hex) of the canonical lines of ``records``, in index order (see the module docstring)."""
    h = hashlib.sha256()
    for r in sorted(records, key=lambda r: r.index):
        h.update(canonical_json(r.to_json()).encode("ascii"))
        h.update(b"\n")
    return h.hexdigest()


def assembly_hash(record: Record) -> str:
    """The sha256 (hex) of the canonical JSON of ``record``'s assembly (see the module docstring)."""
    return hashlib.sha256(canonical_json(record.to_json()["assembly"]).encode("ascii")).hexdigest()
