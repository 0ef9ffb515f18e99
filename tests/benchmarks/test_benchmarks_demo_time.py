"""The demo timing benchmark on a tiny demo: one fresh run per condition, the busy loop stopped afterwards."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_demo_time_quick_times_a_fresh_demo_idle_and_busy(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.demo_time", "--quick", "--scratch", str(tmp_path / "s"),
                           "--results-dir", str(tmp_path / "res")], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads((tmp_path / "res" / "demo_time_quick.json").read_text())
    assert set(res["runs"]) == {"idle", "busy"} and all(len(v) == 1 for v in res["runs"].values())
    for r in (r for runs in res["runs"].values() for r in runs):
        assert 0 < r["cpu_seconds"] and 0 < r["wall_seconds"]
    assert (tmp_path / "s" / "idle0" / "demo.json").exists()  # a real demo ran and wrote its summary
    busy = subprocess.run(["pgrep", "-f", "while True: pass"], capture_output=True, text=True)
    assert busy.stdout.strip() == ""  # the busy loop does not outlive the benchmark


def test_an_unknown_condition_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.demo_time", "--conditions", "idle,loud"], cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr and "conditions are idle, busy" in proc.stderr
