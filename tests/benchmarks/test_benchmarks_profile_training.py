"""Smoke run of benchmarks/profile_training.py through its real entry point, with a tiny budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_profile_training_quick(tmp_path, tiny_dataset_dir):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.profile_training", "--quick", "--data",
                           str(tiny_dataset_dir), "--threads", "1", "2", "--results-dir", str(tmp_path)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "profile_training_quick.json").read_text())
    assert res["num_assemblies"] == 30 and set(res["bc"]) == set(res["validity"]) == {"1", "2"}
    for t, runs in res["bc"].items():
        (r,) = runs
        assert r["threads"] == int(t) and r["steps"] == 3 and r["states"] > 0
        assert set(r["wall"]) == {"collate", "forward", "backward", "optimizer", "validation"}
        assert r["states_per_s"] > 0 and all(v >= 0 for v in r["cpu"].values())
    from agents import ValidityModelConfig

    floor = ValidityModelConfig().min_steps  # the default fit runs at least this many steps
    assert all(r[0]["num_pair_samples"] > 0 and r[0]["default_steps"] >= floor for r in res["validity"].values())
    md = (tmp_path / "profile_training_quick.md").read_text()
    assert "do not edit by hand" in md and "| threads | collate | forward |" in md
