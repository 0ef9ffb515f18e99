"""Smoke run of benchmarks/stability_settle.py through its real entry point, with a tiny budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_stability_settle_quick(tmp_path):
    pytest.importorskip("asp_gym.generator3d", reason="the 3D frame generator has not landed on this branch yet")
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.stability_settle", "--quick",
                           "--results-dir", str(tmp_path)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "stability_settle_quick.json").read_text())
    assert res["states"] == 12 and res["stable_checks"] == 12
    assert res["settle_tests"] >= res["stable_checks"] + res["held_checks"]  # + the load-aware diagnostic's
    assert 0.0 <= res["agreement_own_weight"] <= 1.0
    assert res["held_checks"] >= res["states_with_held"] > 0
    agreeing = round(res["agreement"] * res["states"])
    assert agreeing == res["states"] - len(res["examples"])  # every disagreeing state is recorded (at most 10)
    assert sum(v["states"] for v in res["by_size"].values()) == 12
    assert res["command"].endswith("-m benchmarks.stability_settle --quick")
    assert "do not edit by hand" in (tmp_path / "stability_settle_quick.md").read_text()
