"""Editing copies of a dataset directory in tests: the corrupt and hostile files the readers must refuse."""

from __future__ import annotations

import gzip
import json
import shutil
from collections.abc import Callable
from pathlib import Path


def copy_dataset(reference: Path, tmp_path: Path, name: str = "c") -> Path:
    """A copy of dataset directory ``reference`` as ``tmp_path / name``."""
    path = tmp_path / name
    shutil.copytree(reference, path)
    return path


def rewrite_shard(path: Path, fn: Callable[[list[str]], list[str]]) -> None:
    """Replace the lines of ``path``'s first shard by ``fn(lines)`` (gzip again; the sha256 no longer matches)."""
    f = path / "shard-00000.jsonl.gz"
    lines = gzip.decompress(f.read_bytes()).decode().splitlines()
    f.write_bytes(gzip.compress(("\n".join(fn(lines)) + "\n").encode()))


def edit_manifest(path: Path, fn: Callable[[dict], None]) -> None:
    """Apply ``fn`` to ``path``'s parsed manifest in place and write it back."""
    m = json.loads((path / "manifest.json").read_text())
    fn(m)
    (path / "manifest.json").write_text(json.dumps(m))
