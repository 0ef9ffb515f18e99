"""Smoke run of benchmarks/feasibility.py through its real entry point with a tiny budget (result files go
to a temporary directory, never to benchmarks/results)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_feasibility_benchmark_end_to_end(tiny_dataset_dir, tmp_path):
    import experts

    balanced = tmp_path / "balanced4"
    cfg = experts.GenerationConfig(infeasible_fraction=0.5, min_parts=4, max_parts=4)
    experts.generate_dataset(balanced, 40, cfg, workers=1, progress=False, seed=5, shard_size=40)
    env = dict(os.environ, MPLBACKEND="Agg", MUJOCO_GL="egl", PYTHONWARNINGS="ignore")
    args = ["--train-dataset", str(balanced), "--test-datasets", str(balanced), "--natural-dataset",
            str(tiny_dataset_dir), "--out", str(tmp_path / "run"), "--results-dir", str(tmp_path),
            "--train-sizes", "4", "--test-sizes", "4", "--max-train", "40", "--per-class", "8", "--val-per-class", "4",
            "--scorers", "validity,flow[validity],set_size[binary, thesis]", "--bc-epochs", "1",
            "--validity-min-steps", "100", "--flow-epochs", "3", "--wrapper-scorers", "validity",
            "--wrapper-max-train", "40", "--natural-max", "10"]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.feasibility", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    res = json.loads((tmp_path / "feasibility.json").read_text())
    per = res["by_train_size"]["4"]
    assert set(per) == {"validity", "flow[validity]", "set_size[binary, thesis]"}
    for r in per.values():
        t = r["by_test_size"]["4"]
        assert t["n"] == 16 and 0.0 <= t["roc_auc"] <= 1.0 and "scores" not in t
    w = res["wrapper"]["by_scorer"]["validity"]
    assert w["episodes"] == 10 and w["latency_ms_median"] > 0
    assert 0.0 <= w["infeasible_rejected"] <= 1.0 and 0.0 <= w["feasible_rejected"] <= 1.0
    for png in ("roc", "transfer", "ll_parts", "tsne"):
        assert (tmp_path / f"feasibility_{png}.png").is_file()
    md = (tmp_path / "feasibility.md").read_text()
    assert "ROC AUC on balanced test sets" in md and "`FeasibilityFilter` on natural episodes" in md
    # a rerun reuses every cached job and writes the same figures
    again = subprocess.run([sys.executable, "-m", "benchmarks.feasibility", *args], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=900)
    assert again.returncode == 0 and "reusing" in again.stdout
    assert json.loads((tmp_path / "feasibility.json").read_text())["by_train_size"] == res["by_train_size"]
