"""Smoke run of benchmarks/feasibility_frames3d_kinds.py through its real entry point with a tiny budget: every
kept frame is of its kind by the exact expert, and the counts add up."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_feasibility_frames3d_kinds_quick(tmp_path):
    import experts
    from asp_gym.assembly3d import Assembly3D

    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    args = ["--quick", "--out", str(tmp_path / "out"), "--results-dir", str(tmp_path / "res")]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.feasibility_frames3d_kinds", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "res" / "feasibility_frames3d_kinds_quick.json").read_text())
    assert set(res["by_kind"]) == {"over_hold_budget", "unreachable_part"} and res["feasible_frames"] == 250
    for kind, r in res["by_kind"].items():
        d = res["draws"][kind]
        assert sum(d["drawn_kinds"].values()) == d["draws"] <= 60 and d["drawn_kinds"].get(kind, 0) == r["n"]
        assert r["rejected"]["count"] <= r["n"] == d["found"] <= 2
    stored = json.loads((tmp_path / "out" / "jobs" / "draw_unreachable_part.json").read_text())["result"]
    for a in stored["assemblies"]:  # the kept frames are what they are said to be
        assert experts.explain_infeasible(Assembly3D.from_dict(a), robot=res["robot"]).kind.value == "unreachable_part"
    assert "out of the training distribution" in (tmp_path / "res" / "feasibility_frames3d_kinds_quick.md").read_text()


def test_a_far_reach_that_is_not_two_increasing_distances_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.feasibility_frames3d_kinds", "--far-reach-mm", "900",
                           "600"], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "--far-reach-mm: (900.0, 600.0) is not two distances min < max" in proc.stderr
