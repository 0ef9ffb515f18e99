"""Smoke runs of the BC-versus-RL and episode-throughput benchmarks through their real entry points."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(module: str, *args: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", f"benchmarks.{module}", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]


@pytest.mark.slow
def test_bc_vs_rl_quick(tiny_dataset_dir, tmp_path):
    jobs = "expert,masked_random,bc_8,maskable_ppo_mlp,natural_filter"
    _run("bc_vs_rl", "--quick", "--dataset", str(tiny_dataset_dir), "--demos", "8", "--out", str(tmp_path / "out"),
         "--only", jobs, "--results-dir", str(tmp_path))
    res = json.loads((tmp_path / "bc_vs_rl_quick.json").read_text())
    assert set(res["jobs"]) == set(jobs.split(","))
    j = res["jobs"]
    assert j["expert"]["greedy"]["success_rate"] == 1.0  # feasible held-out assemblies: the ceiling
    rl = j["maskable_ppo_mlp"]
    assert rl["greedy"]["invalid_rate"] == 0.0 and rl["curve"][0]["timesteps"] == 0 and rl["timesteps"] >= 128
    assert rl["search"]["budget_ms"] == 20.0 and rl["search_long"]["episodes"] == res["test_assemblies"]
    assert j["natural_filter"]["filter"]["method"] and j["natural_filter"]["held_out"] == 8
    md = (tmp_path / "bc_vs_rl_quick.md").read_text()
    assert "MaskablePPO + MLP" in md and "FeasibilityFilter" in md and "BC, " in md
    for fig in ("curves.png", "natural.png"):  # (the BC-vs-demonstrations plot needs two BC sizes)
        assert (tmp_path / f"bc_vs_rl_quick_{fig}").stat().st_size > 1000
    assert (tmp_path / "out" / "models" / "bc_8.pt").exists() and (tmp_path / "out" / "jobs" / "bc_8.json").exists()


def test_episode_throughput_quick(tiny_dataset_dir, tmp_path):
    _run("episode_throughput", "--quick", "--dataset", str(tiny_dataset_dir), "--results-dir", str(tmp_path))
    res = json.loads((tmp_path / "episode_throughput_quick.json").read_text())
    assert res["dataset"]["assemblies"] == 60
    assert res["pool"]["mujoco_checker_created"] is False  # no validity table built at reset
    assert res["pool"]["cold"]["steps"] == 3_000 and res["resets_parsed_records"]["resets"] == 60
    assert (tmp_path / "episode_throughput_quick_rates.png").stat().st_size > 1000
