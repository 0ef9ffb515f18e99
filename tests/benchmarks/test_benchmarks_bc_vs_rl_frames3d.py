"""Smoke run of the 3D level's BC-versus-RL benchmark through its real entry point, on a small generated dataset."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def frames_dataset_dir(tmp_path_factory):
    """A real frames3d expert dataset of 40 assemblies of 3-5 parts (MuJoCo checks; seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "frames3d"
    experts.generate_dataset(path, 40, level="frames3d", min_parts=3, max_parts=5, workers=1, progress=False,
                             seed=4, shard_size=40)
    return path


@pytest.mark.slow
def test_bc_vs_rl_frames3d_quick(frames_dataset_dir, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    cmd = [sys.executable, "-m", "benchmarks.bc_vs_rl_frames3d", "--quick", "--dataset", str(frames_dataset_dir),
           "--out", str(tmp_path / "out"), "--results-dir", str(tmp_path)]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "bc_vs_rl_frames3d_quick.json").read_text())
    assert set(res["jobs"]) == {"rl_0", "bc_0", "bcdef_0"} and res["test_assemblies"] >= 2
    rl, bc = res["jobs"]["rl_0"], res["jobs"]["bc_0"]
    assert rl["curve"][0]["timesteps"] == 0 and rl["timesteps"] >= 128 and rl["selected"] in rl["curve"]
    assert rl["test"]["invalid_rate"] == 0.0 and rl["test"]["episodes"] == res["test_assemblies"]  # masked
    assert rl["network"]["features"]["level"] == "frames3d" and bc["network"]["features"]["level"] == "frames3d"
    lo, hi = rl["test"]["success_ci95"]
    assert lo <= rl["test"]["success_rate"] <= hi
    for tag in ("masked", "unmasked"):  # the batched greedy BC acts as BCPolicy.act, episode by episode
        assert bc[f"val_{tag}"] == bc[f"val_{tag}_bcpolicy_act"]
    assert bc["test_masked"]["invalid_rate"] == 0.0 and len(rl["load"]) == len(bc["load"]) == 2
    md = (tmp_path / "bc_vs_rl_frames3d_quick.md").read_text()
    assert "MaskablePPO + graph" in md and "privileged" in md and "BC, relational, greedy unmasked" in md
    default = res["jobs"]["bcdef_0"]  # train_bc's defaults as a user gets them: validity model, plans, no mask
    assert default["validity"] and default["mode"] == "plan" and not default["use_action_mask"]
    assert default["test"]["episodes"] == res["test_assemblies"] and "`train_bc` defaults" in md
    assert (tmp_path / "bc_vs_rl_frames3d_quick_curve.png").stat().st_size > 1000
    assert (tmp_path / "out" / "models" / "rl_0.pt").exists() and (tmp_path / "out" / "jobs" / "bc_0.json").exists()
