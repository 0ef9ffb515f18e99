"""Smoke run of benchmarks/feasibility_binary.py through its real entry point with a tiny budget (result
files go to a temporary directory, never to benchmarks/results)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_feasibility_binary_benchmark_end_to_end(tmp_path):
    import experts

    data = tmp_path / "balanced4"
    cfg = experts.GenerationConfig(infeasible_fraction=0.5, min_parts=4, max_parts=4)
    experts.generate_dataset(data, 40, cfg, workers=1, progress=False, seed=5, shard_size=40)
    env = dict(os.environ, MPLBACKEND="Agg", MUJOCO_GL="egl", PYTHONWARNINGS="ignore")
    args = ["--train-dataset", str(data), "--balanced-dataset", str(data), "--test-datasets", str(data),
            "--out", str(tmp_path / "run"), "--results-dir", str(tmp_path), "--sizes", "4", "--max-train", "30",
            "--per-class", "8", "--val-per-class", "4", "--epochs", "1", "--thesis-epochs", "2", "--repeat", "3"]
    script = ["-m", "benchmarks.feasibility_binary"]
    proc = subprocess.run([sys.executable, *script, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    res = json.loads((tmp_path / "feasibility_binary.json").read_text())
    per = res["by_size"]["4"]
    assert list(per) == res["variants"] and len(per) == 4
    assert per["natural, thesis epochs"]["epochs"] == 2 and per["natural"]["epochs"] == 1
    base = per["natural"]["train_infeasible"]
    assert per["natural, infeasible x K"]["train_samples_records"] == per["natural"]["train_assemblies"] + 2 * base
    for r in per.values():
        assert 0.0 <= r["roc_auc"] <= 1.0
        assert sum(r["test_infeasible_by_kind"].values()) == 8  # every infeasible test assembly has one kind
    assert "binary set-size baseline" in (tmp_path / "feasibility_binary.md").read_text()
    again = subprocess.run([sys.executable, *script, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=900)
    assert again.returncode == 0 and again.stdout.count("reusing") == 4
