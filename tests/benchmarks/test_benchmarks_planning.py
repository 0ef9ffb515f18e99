"""Smoke runs of the planning benchmarks (planning_time.py, default_planner.py) through their real entry
points, with tiny budgets; result files go to a temporary directory, never to benchmarks/results."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg", MUJOCO_GL="egl", PYTHONWARNINGS="ignore")
    proc = subprocess.run([sys.executable, "-m", f"benchmarks.{module}", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


@pytest.mark.slow
def test_planning_time_every_head(tiny_dataset_dir, tmp_path):
    _run("planning_time", "--dataset", str(tiny_dataset_dir), "--out", str(tmp_path / "run"), "--epochs", "1",
         "--sizes", "3", "9", "--per-size", "2", "--time-budget", "0.2", "--validity-min-steps", "100",
         "--results-dir", str(tmp_path))
    res = json.loads((tmp_path / "planning_time.json").read_text())
    assert res["heads"] == ["network", "validity", "network_min_validity"]  # one command, every head
    assert set(res["by_size"]) == {"3", "9"}
    for head in res["heads"]:
        assert 0.0 <= res["by_size"]["9"][head]["replay_success"] <= 1.0
        assert res["by_size"]["9"][head]["plan_ms_median"] > 0
    md = (tmp_path / "planning_time.md").read_text()
    assert "head `validity`" in md and "head `network_min_validity`" in md
    ckpt = res["checkpoint"]
    _run("planning_time", "--checkpoint", ckpt, "--heads", "validity", "--sizes", "3", "--per-size", "2",
         "--results-dir", str(tmp_path), "--name", "again")
    again = json.loads((tmp_path / "planning_time_again.json").read_text())
    assert again["heads"] == ["validity"] and again["robot"] == "iiwa7"


def test_default_planner_data_are_a_suite_splits_config_with_each_robot():
    import dataclasses

    from benchmarks import default_planner as dp
    from experts.suite_specs import RESERVED_SEEDS, get_suite

    split = get_suite("flat-v0").split("test")
    offset, num = dp.data_config(dp.Args(), "iiwa7_offset")
    assert offset.seed == split.config.seed and offset.seed in RESERVED_SEEDS and num == split.num_assemblies
    assert offset.robot == "iiwa7_offset" and (offset.min_parts, offset.max_parts) == (3, 7)
    own, _ = dp.data_config(dp.Args(), split.config.robot)  # the split's robot: the split's own records
    assert own == dataclasses.replace(split.config, workers=1)


@pytest.mark.slow
def test_default_planner_offset_robot(tmp_path):
    import experts
    from experts.suite_hash import assembly_hash
    from experts.suite_specs import RESERVED_SEEDS

    _run("default_planner", "--robots", "iiwa7_offset", "--num-assemblies", "40", "--train-assemblies", "25",
         "--epochs", "1", "--max-test", "6", "--validity-min-steps", "100", "--out", str(tmp_path / "run"), "--results-dir", str(tmp_path))
    res = json.loads((tmp_path / "default_planner.json").read_text())
    (row,) = res["runs"]
    # the data come from a reserved suite seed, not from the development data the defaults were chosen on
    # (before: seed 0 and the default config, i.e. records of runs/data/default20k)
    assert row["data_seed"] in RESERVED_SEEDS
    experts.generate_dataset(tmp_path / "dev", 40, seed=0, robot="iiwa7_offset", workers=1, progress=False)
    used = {assembly_hash(r) for r in experts.load_dataset(row["dataset"])}
    assert len(used) == 40 and not used & {assembly_hash(r) for r in experts.load_dataset(tmp_path / "dev")}
    assert row["robot"] == row["default_robot"] == "iiwa7_offset"  # the robot travels with the data
    assert row["default"]["variant"] == "relational" and row["default"]["head"] == "validity"
    assert row["thesis"]["variant"] == "thesis" and row["thesis"]["head"] == "network"
    assert row["default"]["episodes"]["episodes"] == row["test_assemblies"] == 6
    assert "iiwa7_offset" in (tmp_path / "default_planner.md").read_text()
