"""Smoke run of benchmarks/bc_defaults_speed.py through its real entry point, with a tiny budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bc_defaults_speed_quick(tmp_path, tiny_dataset_dir):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.bc_defaults_speed", "--quick", "--train-data",
                           str(tiny_dataset_dir), "--val-data", str(tiny_dataset_dir), "--results-dir", str(tmp_path)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "bc_defaults_speed_quick.json").read_text())
    assert [r["arm"] for r in res["rows"]] == ["before", "after"] and res["num_train"] == 12 and res["num_val"] == 5
    before, after = res["rows"]
    assert before["train_config"]["lr_schedule"] == "constant" and after["train_config"]["lr_schedule"] == "one_cycle"
    assert before["validity_config"]["min_steps"] == 5 == after["validity_config"]["min_steps"]  # --quick cuts both
    for r in res["rows"]:
        assert r["wall_s"] > 0 and r["cpu_s"] > 0 and r["epochs_run"] == 1 and r["val_loss"] > 0
        assert 0 <= r["validity_error"] <= 1
        for key in ("network_head", "default_planner"):
            rep = r[key]
            assert rep["assemblies"] == 5 and 0 <= rep["successes"] <= 5
            lo, hi = rep["interval95"]
            assert lo - 1e-9 <= rep["rate"] <= hi + 1e-9  # (the Wilson bounds are floats)
        assert r["network_head"]["head"] == "network" and r["default_planner"]["head"] == "validity"
    md = (tmp_path / "bc_defaults_speed_quick.md").read_text()
    assert "| before |" in md and "| after |" in md and "default planner top-1 on val [95%]" in md
