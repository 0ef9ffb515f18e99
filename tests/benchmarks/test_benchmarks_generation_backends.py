"""Smoke run of benchmarks/generation_backends.py with a tiny budget, in this process (its Ray session is
the ``ray_cluster`` fixture's), its result files in a temporary directory."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_generation_backends_smoke(ray_cluster, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    bench = importlib.import_module("benchmarks.generation_backends")
    res = bench.main(["--quick", "--results-dir", str(tmp_path)])
    stored = json.loads((tmp_path / "generation_backends_quick.json").read_text())
    md = (tmp_path / "generation_backends_quick.md").read_text()
    assert set(res["summary"]) == {"processes", "ray, running cluster"} == set(stored["summary"])
    assert all(s["identical_bytes"] for s in res["summary"].values())  # both backends: the same bytes
    assert res["label_15"]["assemblies"] >= 2 and res["label_15"]["ms_per_assembly"] > 0
    assert [p["cores"] for p in res["projection"]] == [1, 2, 8, 32, 128, 512]
    assert "| ray, running cluster |" in md and "Projection: 10,000 assemblies of 15 parts" in md
    assert "--results-dir" not in stored["command"]
