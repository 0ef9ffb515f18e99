"""Benchmarks check their output directories before any work: a bad ``--results-dir`` or ``--out`` is one
line naming the flag, and nothing is written."""

from __future__ import annotations

import json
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


def test_every_benchmark_module_imports_as_a_package_without_setting_mujoco_gl():
    modules = sorted(f"benchmarks.{p.stem}" for p in (ROOT / "benchmarks").glob("*.py") if p.stem != "__init__")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYTHONPATH")}
    code = ("import importlib, os, sys; [importlib.import_module(m) for m in sys.argv[1:]]; "
            "print(os.environ.get('MUJOCO_GL'))")
    proc = subprocess.run([sys.executable, "-c", code, *modules], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "None"  # the Makefile and the CLI set it, not an import


def test_md_table_formats_cells_and_aligns_columns(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks._common import md_table

    assert md_table(["a", "b", "c"], [["x", 0.5, None], [3, float("nan"), "y"]], align="lr") == (
        "| a | b | c |\n|---|---:|---|\n| x | 0.500 | - |\n| 3 | - | y |")


def _scripts():
    root = Path(__file__).resolve().parents[2] / "benchmarks"
    return sorted(p for p in root.glob("*.py") if '__name__ == "__main__"' in p.read_text(encoding="utf-8"))


@pytest.mark.parametrize("script", _scripts(), ids=lambda p: p.name)
def test_every_script_says_how_to_run_it_when_run_as_a_file(script):
    """`python benchmarks/NAME.py` cannot import the benchmarks package; each script guards its first import
    of it and names the `python -m benchmarks.NAME` command instead of a traceback."""
    source = script.read_text(encoding="utf-8")
    assert f"`python -m benchmarks.{script.stem}`" in source
    assert "except ModuleNotFoundError as missing" in source


def test_a_script_run_as_a_file_exits_with_one_line():
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "summarize.py"
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True,
                          cwd=script.parents[1], timeout=300)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "benchmarks/summarize.py: run it from the repository root as `python -m benchmarks.summarize`"]


def test_every_result_file_written_records_the_code_version_and_the_checkout(tmp_path):
    from dataclasses import dataclass

    from benchmarks import _common as C
    from benchmarks.code_version import code_version

    @dataclass
    class Args:
        results_dir: str = str(tmp_path)

    C.write_outputs("tiny", Args(), {"value": 1}, "# tiny", command="python -m benchmarks.tiny")
    env = json.loads((tmp_path / "tiny.json").read_text())["environment"]
    assert env["code_version"] == code_version() and len(env["code_version"]["sources"]) == 16
    git = env["git"]  # this test runs from a git checkout (CI clones one)
    assert git is None or (len(git.removesuffix("-dirty")) >= 7 and " " not in git)


def test_the_recorded_command_is_the_one_that_computes_every_job():
    from benchmarks._common import command_line

    argv = ["--max-folds", "0", "--only", "fold1,fold2", "--report-only", "--results-dir", "/tmp/x", "--seed=3",
            "--only=fold0", "--results-dir=/tmp/y"]
    assert command_line("benchmarks.tiny", argv) == ".venv/bin/python -m benchmarks.tiny --max-folds 0 --seed=3"


def test_result_files_write_the_home_directory_as_a_tilde(tmp_path):
    from dataclasses import dataclass

    from benchmarks import _common as C

    home = str(Path.home())

    @dataclass
    class Args:
        data: str = f"{home}/.cache/asp_gym/suites/flat-v0/train"
        results_dir: str = str(tmp_path)

    C.write_outputs("tiny", Args(), {"value": 1}, "# tiny", command=f"python -m benchmarks.tiny --data {home}/x")
    stored = json.loads((tmp_path / "tiny.json").read_text())
    assert stored["args"]["data"] == "~/.cache/asp_gym/suites/flat-v0/train"
    assert stored["command"] == "python -m benchmarks.tiny --data ~/x"
    assert "~/x" in (tmp_path / "tiny.md").read_text()
    assert C.portable({"a": [f"{home}/y", 3, (f"{home}/z",)]}) == {"a": ["~/y", 3, ("~/z",)]}
