"""Smoke run of benchmarks/explain_agreement.py through its real entry point, with a tiny budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_explain_agreement_quick(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "benchmarks.explain_agreement", "--quick",
                           "--results-dir", str(tmp_path)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((tmp_path / "explain_agreement_quick.json").read_text())
    c = res["counts"]
    assert c["assemblies"] == 20 and c["feasible"] + c["infeasible"] == 20
    for passed, total in (("agree_expert", "assemblies"), ("agree_brute_force", "brute_forced"),
                          ("largest_set_matches", "largest_set_brute_forced"), ("replay_ok", "replayed"),
                          ("reasons_ok", "reasons")):
        assert c[passed] == c[total], (passed, c)
    assert res["command"].endswith("-m benchmarks.explain_agreement --quick")
    assert "do not edit by hand" in (tmp_path / "explain_agreement_quick.md").read_text()
    assert (tmp_path / "explain_agreement_quick_kinds.png").stat().st_size > 1000
