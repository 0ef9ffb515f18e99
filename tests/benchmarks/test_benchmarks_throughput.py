"""Smoke runs of the throughput benchmarks through their real entry points, with tiny budgets."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(module: str, results: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", f"benchmarks.{module}", "--quick", "--results-dir",
                           str(results)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def test_expert_throughput_quick(tmp_path):
    _run("expert_throughput", tmp_path)
    res = json.loads((tmp_path / "expert_throughput_quick.json").read_text())
    assert set(res["per_size"]) == {"3", "5", "15"}
    assert res["brute_force"]["5"]["orders"] == 120  # 5! orders replayed
    assert res["command"].endswith("-m benchmarks.expert_throughput --quick")  # --results-dir is not part of the command
    md = (tmp_path / "expert_throughput_quick.md").read_text()
    assert "do not edit by hand" in md and f"{res['mix_3_7']['rate_per_s']:.1f} assemblies/s" in md
    for name in ("throughput.png", "speedup.png"):
        assert (tmp_path / f"expert_throughput_quick_{name}").stat().st_size > 1000


def test_env_throughput_quick(tmp_path):
    _run("env_throughput", tmp_path)
    res = json.loads((tmp_path / "env_throughput_quick.json").read_text())
    assert set(res["table_build_ms"]) == {"3", "7"}
    assert res["args"]["steps"] == 500
    assert (tmp_path / "env_throughput_quick_results.png").stat().st_size > 1000
