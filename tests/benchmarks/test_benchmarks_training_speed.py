"""Smoke run of benchmarks/training_speed.py through its real entry point, with a tiny budget (this checkout
only: the before/after comparison needs a second tree, which the committed result file shows)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_training_speed_quick(tmp_path, tiny_dataset_dir):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.training_speed", "--quick", "--data",
                           str(tiny_dataset_dir), "--results-dir", str(tmp_path)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "training_speed_quick.json").read_text())
    assert res["before"] is None and list(res["trees"]) == ["after"]
    whats = [r["what"] for r in res["rows"]]
    assert whats == ["maskable_ppo + graph", "ppo + graph", "dqn + graph", "maskable_ppo + mlp", "train_bc defaults"]
    for r in res["rows"][:4]:
        assert r["steps"] == 64 and r["steps_per_s"] > 0 and r["cpu_s"] > 0
    bc = res["rows"][4]
    assert bc["samples"] > 0 and bc["epochs"] >= 1 and bc["samples_per_s"] > 0
    md = (tmp_path / "training_speed_quick.md").read_text()
    assert "| train_bc defaults | seconds (samples/s) |" in md


def test_a_failing_measurement_names_the_tree_and_shows_its_error(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks.training_speed import _measure

    with pytest.raises(SystemExit, match=rf"(?s)^training_speed: a measurement on {re.escape(str(tmp_path))} failed:\n"
                                         r".*ZeroDivisionError"):
        _measure(tmp_path, "1 / 0", {})


def test_no_bc_assemblies_measures_only_the_rl_arms(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import benchmarks.training_speed as ts

    calls = []
    monkeypatch.setattr(ts, "_measure", lambda tree, code, payload: calls.append(code) or (
        {"calibration_ms": 50.0} if code == ts._CALIBRATE else
        {"wall_s": 2.0, "cpu_s": 1.0, "steps": 8, "steady_steps": 4, "steady_s": 0.5, "load_1min": 1.0}))
    res = ts.run(ts.Args(data=str(tmp_path), bc_assemblies=0, rl_steps=8))
    assert [r["what"] for r in res["rows"]] == [f"{a} + {e}" for a, e in ts.ARMS]
    assert calls == [ts._CALIBRATE, ts._RL] * len(ts.ARMS) and res["rows"][0]["steps_per_cpu_s"] == 8.0
    assert res["rows"][0]["steady_steps_per_s"] == 8.0 and res["rows"][0]["calibration_ms"] == 50.0
    md, _ = ts.report(ts.Args(data=str(tmp_path), bc_assemblies=0), res)
    assert "| train_bc defaults | seconds (samples/s) | - (-) |" in md
    assert "| maskable_ppo + graph | steady env steps/s (wall, second half) | 8 |" in md
    assert "| calibration loop, ms, min-max (lower: a faster machine then) | 50-50 |" in md
