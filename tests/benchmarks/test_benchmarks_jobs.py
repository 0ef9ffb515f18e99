"""The benchmarks' job runner (benchmarks/_jobs.py): jobs as concurrent Ray tasks on a local 2-CPU cluster
give the results of the sequential run, are stored by the driver in the same cache files, are reused, and
are retried when their worker dies; bad flags are one-line errors."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TIMING = ("seconds", "_ms")  # wall-clock fields: the only ones allowed to differ between runs

pytestmark = pytest.mark.slow  # a Ray cluster takes seconds to start


@pytest.fixture(scope="module")
def bench():
    """The benchmark modules (the repository root on sys.path, as for ``python -m benchmarks.NAME``)."""
    import importlib

    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(ROOT))
        names = ("_common", "_jobs", "sequence_prediction", "code_version")
        yield {name: importlib.import_module(f"benchmarks.{name}") for name in names}


def _without_timings(x):
    if isinstance(x, dict):
        return {k: _without_timings(v) for k, v in x.items() if not (isinstance(k, str) and any(t in k for t in TIMING))}
    if isinstance(x, list):
        return [_without_timings(v) for v in x]
    return x


def test_two_cv_folds_as_ray_tasks_equal_the_sequential_run(bench, ray_cluster, tiny_dataset_dir, tmp_path):
    sp, C = bench["sequence_prediction"], bench["_common"]
    flags = ["--dataset", str(tiny_dataset_dir), "--folds", "2", "--epochs", "1", "--max-assemblies", "24",
             "--variant", "thesis", "--replay", "table", "--no-validated", "--threads", "1"]
    seq = sp.run(C.parse_args(sp.Args, [*flags, "--out", str(tmp_path / "seq")], ""))
    par = sp.run(C.parse_args(sp.Args, [*flags, "--out", str(tmp_path / "ray"), "--backend", "ray"], ""))
    assert [f["fold"] for f in par["per_fold"]] == [0, 1]
    assert _without_timings(par) == _without_timings(seq)
    for i in (0, 1):  # the fold caches, written by the driver, hold the same results
        stored = [json.loads((tmp_path / d / "folds" / f"fold{i}.json").read_text()) for d in ("seq", "ray")]
        assert _without_timings(stored[0]) == _without_timings(stored[1])
        assert (tmp_path / "ray" / "models" / f"fold{i}.pt").exists()  # saved by the task, in this directory
    again = sp.run(C.parse_args(sp.Args, [*flags, "--out", str(tmp_path / "ray"), "--backend", "ray",
                                          "--report-only"], ""))
    assert again["per_fold"] == par["per_fold"]  # reused from the cache


def test_jobs_run_concurrently_and_results_are_stored_by_the_driver(bench, ray_cluster, tmp_path):
    J, C = bench["_jobs"], bench["_common"]

    @dataclass
    class Args(J.JobArgs):
        out: str = field(default=str(tmp_path / "out"), metadata={"help": "out"})
        only: str = field(default="", metadata={"help": "only"})
        report_only: bool = field(default=False, metadata={"help": "report only"})

    def meet(i: int):
        def fn():  # each job waits for the other: they finish only if both run at the same time
            (tmp_path / f"arrived-{i}").touch()
            deadline = time.monotonic() + 60
            while not (tmp_path / f"arrived-{1 - i}").exists():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"job {i}: the other job never started")
                time.sleep(0.01)
            return {"pid": os.getpid(), "value": np.float32(i) / 4, "arr": np.arange(3) * i}
        return fn

    args = C.parse_args(Args, ["--backend", "ray"], "")
    got = J.cached_jobs(args, [J.Job(f"meet_{i}", {"i": i}, meet(i)) for i in (0, 1)])
    assert list(got) == ["meet_0", "meet_1"]
    assert got["meet_0"]["pid"] != got["meet_1"]["pid"] and os.getpid() not in {r["pid"] for r in got.values()}
    assert got["meet_1"]["value"] == 0.25 and got["meet_1"]["arr"] == [0, 1, 2]  # plain JSON, as cached_job
    for i in (0, 1):
        stored = json.loads((tmp_path / "out" / "jobs" / f"meet_{i}.json").read_text())
        assert stored == {"key": C.job_key({"i": i}), "result": got[f"meet_{i}"]}  # with the code version
        assert stored["key"]["code"] == bench["code_version"].code_version()

    def must_not_run():
        raise AssertionError("a stored job was recomputed")

    reused = J.cached_jobs(args, [J.Job(f"meet_{i}", {"i": i}, must_not_run) for i in (0, 1)])
    assert reused == got
    only = C.parse_args(Args, ["--backend", "ray", "--only", "fresh_a"], "")
    picked = J.cached_jobs(only, [J.Job("fresh_a", {}, lambda: 1), J.Job("fresh_b", {}, must_not_run)])
    assert picked == {"fresh_a": 1, "fresh_b": None}
    assert C.cached_job(args, "fresh_a", {}, must_not_run) == 1  # the same cache as _common.cached_job


def test_a_job_whose_worker_dies_is_retried(bench, ray_cluster, tmp_path):
    J = bench["_jobs"]

    def dies_once():
        marker = tmp_path / "died"
        if not marker.exists():
            marker.touch()
            os._exit(1)
        return "done"

    args = type("Args", (), {"backend": "ray", "address": None, "job_cpus": 1, "threads": None})()
    seen = []
    assert J.run_jobs(args, {"flaky": dies_once}, on_result=lambda n, r: seen.append((n, r))) == {"flaky": "done"}
    assert seen == [("flaky", "done")] and (tmp_path / "died").exists()


@pytest.mark.parametrize(("flags", "match"), [
    (["--backend", "dask"], "invalid choice: 'dask'"),
    (["--address", "10.0.0.1:6379"], "the address is for backend='ray'"),
    (["--job-cpus", "0"], "--job-cpus 0: use an integer >= 1"),
    (["--backend", "ray", "--address", "nonsense"], "address='nonsense': not a Ray cluster address"),
])
def test_bad_job_flags_are_one_line_errors(bench, capsys, flags, match):
    J, C = bench["_jobs"], bench["_common"]
    with pytest.raises(SystemExit) as info:
        J.run_jobs(C.parse_args(J.JobArgs, flags, ""), {"a": lambda: 1})
    assert match in str(info.value) + capsys.readouterr().err

