"""Smoke runs of the 3D level's benchmarks through their real entry points, with tiny budgets."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(module: str, results: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", f"benchmarks.{module}", "--quick", "--results-dir",
                           str(results)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((results / f"{module}_quick.json").read_text())
    assert res["command"].endswith(f"-m benchmarks.{module} --quick")
    assert "do not edit by hand" in (results / f"{module}_quick.md").read_text()
    return res


@pytest.mark.slow
def test_pairwise_gap_quick(tmp_path):
    res = _run("pairwise_gap", tmp_path)
    assert set(res["flat"]) == set(res["frames3d"]) == {"3", "5"}
    assert all(v == 0.0 for v in res["flat"].values())  # exact by construction on the flat level
    d = res["detail"]["frames3d"]["5"]
    assert res["frames3d"]["5"] == d["differ"] / d["pairs"] and d["assemblies"] == 2


@pytest.mark.slow
def test_frames3d_difficulty_quick(tmp_path):
    res = _run("frames3d_difficulty", tmp_path)
    for level in ("frames3d", "flat"):
        for s in res[level].values():
            assert s["assemblies"] == 3 and 0.0 <= s["infeasible_share"] <= 1.0
            assert abs(sum(s["infeasible_by_kind"].values()) - s["infeasible_share"]) < 1e-9 or level == "flat"


@pytest.mark.slow
def test_frames3d_speed_quick(tmp_path):
    res = _run("frames3d_speed", tmp_path)
    assert set(res["table"]) == {"3", "7"} and res["labelling"]["assemblies"] == 6
    assert res["env_steps_per_s"]["raw"] > 0 and res["env_steps_per_s"]["gym.make"] > 0


def test_masked_random_success_is_exact_on_a_tiny_table():
    import numpy as np

    from asp_gym.core import ValidityTable
    from benchmarks.frames3d_difficulty import masked_random_success

    # three parts; part 2 is blocked once part 0 is placed: of the 6 orders, valid ones must place 2 before 0
    reach = np.ones((3, 1), dtype=bool)
    blocked = np.array([[0], [0], [1]], dtype=np.int64)
    table = ValidityTable(reach, blocked, np.array([6, 5, 3]), np.array([True, True, True]))
    # P = 1/3 [P({0})=0 ... ] : from {}: 0 -> dead for 2 (then only 1, 2 blocked) ; exact value by hand
    # {} -> 0 (1/3): then 1 valid, 2 blocked -> {0,1}: 2 blocked -> dead: 0
    # {} -> 1 (1/3): then 0 or 2 (1/2 each): {1,0}: 2 blocked -> 0; {1,2}: 0 -> success 1  => 1/2
    # {} -> 2 (1/3): then 0 or 1: both lead to success => 1
    assert abs(masked_random_success(table) - (0 + 0.5 + 1) / 3) < 1e-12


@pytest.mark.slow
def test_frames3d_expert_quick(tmp_path):
    res = _run("frames3d_expert", tmp_path)
    assert res["assemblies"] == 4 and res["mismatches"] == 0 and res["env_replay_failures"] == 0
    assert sum(v["assemblies"] for v in res["by_size"].values()) == 4
