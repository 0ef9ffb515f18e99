"""Smoke run of benchmarks/feasibility_frames3d.py through its real entry point with a tiny budget (result
files go to a temporary directory, never to benchmarks/results), and its bootstrap interval on known cases."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_feasibility_frames3d_quick(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    args = ["--quick", "--out", str(tmp_path / "out"), "--results-dir", str(tmp_path / "res"),
            "--scorers", "set_size[single, relational, final stability],flow[latent, relational]"]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.feasibility_frames3d", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "res" / "feasibility_frames3d_quick.json").read_text())
    assert set(res["by_scorer"]) == {"set_size[single, relational, final stability]", "flow[latent, relational]"}
    for r in res["by_scorer"].values():
        for split in ("val", "test-infeasible", "test"):
            m = r["splits"][split]
            assert m["feasible"] == m["infeasible"] == 20 and 0.0 <= m["roc_auc"] <= 1.0
            assert set(m["by_kind"]) <= {"unstable", "over_hold_budget", "holder_blocks", "ordering_conflict",
                                         "unreachable_part", "no_valid_first_part"}
    stands = res["by_scorer"]["set_size[single, relational, final stability]"]["splits"]["test-infeasible"]
    assert stands["by_kind"]["unstable"]["roc_auc"] == 1.0  # the given rule rejects every unstable frame
    f = res["filter"]
    assert f["scorer"] == res["best"] and f["episodes"] == 40
    assert f["infeasible_rejected"]["of"] + f["feasible_rejected"]["of"] == 40
    assert "FeasibilityFilter" in (tmp_path / "res" / "feasibility_frames3d_quick.md").read_text()


def test_bootstrap_auc_on_known_cases():
    from benchmarks.feasibility_frames3d import bootstrap_auc

    auc, ci = bootstrap_auc([0.9, 0.8, 0.1, 0.2], [1, 1, 0, 0], 200, 0)
    assert auc == 1.0 and ci == [1.0, 1.0]
    auc, _ = bootstrap_auc([0.5, 0.5, 0.5], [1, 0, 0], 10, 0)
    assert auc == 0.5  # ties count half
    auc, ci = bootstrap_auc([0.1, 0.9, 0.4, 0.6], [1, 0, 1, 0], 500, 1)
    assert auc == 0.0 and ci[0] <= ci[1]
    rng = np.random.default_rng(0)
    s, y = rng.normal(size=400), rng.integers(0, 2, 400)
    auc, ci = bootstrap_auc(s, y, 500, 0)
    assert ci[0] < auc < ci[1] and ci[1] - ci[0] < 0.2
    assert bootstrap_auc([0.1], [1], 10, 0)[1] is None
