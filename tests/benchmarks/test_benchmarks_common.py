"""Benchmarks check their output directories before any work: a bad ``--results-dir`` or ``--out`` is one
line naming the flag, and nothing is written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("flag", ["--results-dir", "--out"])
def test_a_file_as_an_output_directory_is_refused_before_any_work(tmp_path, flag):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore")
    other = "--out" if flag == "--results-dir" else "--results-dir"
    args = [flag, str(blocker), other, str(tmp_path / "ok"), "--train-dataset", str(tmp_path / "no_such_dataset")]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.feasibility_binary", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines() == [f"error: {blocker}: is a file; the {flag} directory must be a "
                                                "directory (choose another path)"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing created, the dataset never read
