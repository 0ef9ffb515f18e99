"""What the README's results section is built from: the committed result files and the formats of their figures
(shared by :mod:`benchmarks.summarize` and its section writers)."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["RESULTS", "load", "fmt", "src_link"]

RESULTS = Path(__file__).resolve().parent / "results"
"""The committed result files."""


def load(name: str) -> dict | None:
    """The result file ``benchmarks/results/<name>.json``, or None when it is not there."""
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def fmt(x, nd: int = 3, pct: bool = False) -> str:
    """A figure with ``nd`` digits (``pct``: as a percentage with ``nd - 2`` decimals); ``-`` for None or NaN."""
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    return f"{100 * x:.{max(nd - 2, 0)}f}%" if pct else f"{x:.{nd}f}"


def src_link(name: str) -> str:
    """The README link to result ``name``."""
    return f"[{name}.json](benchmarks/results/{name}.json)"
