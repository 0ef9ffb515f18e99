"""A benchmark's independent jobs (cross-validation folds, transfer jobs, ablation settings): run one after
another in this process, or each as a Ray task.

A script's ``Args`` dataclass inherits :class:`JobArgs` (``--backend``, ``--address``, ``--job-cpus``) and
hands its jobs to :func:`run_jobs` (name -> function) or :func:`cached_jobs` (:func:`_common.cached_job` for
many jobs). With ``--backend processes`` (the default) the jobs run one after another in this process,
exactly as :func:`_common.cached_job` runs them (split them between processes with the scripts' ``--only``).
With ``--backend ray`` they run concurrently as Ray tasks, each reserving ``--job-cpus`` CPUs of the
cluster (and using as many torch threads, unless ``--threads`` says otherwise); a task whose worker or
node dies is retried (:data:`experts.ray_backend.MAX_RETRIES`). Either way every result is stored by this
process, atomically, as soon as its job is done (a killed run keeps the finished jobs; a rerun reuses
them), in the same files and format: the backend changes neither what is computed nor what is cached.

On a cluster (``--address``, see docs/scale-out.md), every node needs asp-gym installed;
the scripts' own modules are sent with the tasks. A task runs in this process's working directory when
that directory exists on its node, so relative ``--dataset`` / ``--out`` paths work on a shared
filesystem; the results are written here, model checkpoints a job saves by the node that trains it.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks import _common as C

__all__ = ["JobArgs", "Job", "run_jobs", "cached_jobs"]

BACKENDS = ("processes", "ray")


@dataclass
class JobArgs:
    """The job-runner flags every job-based benchmark's ``Args`` inherits."""

    backend: str = field(default="processes", metadata={
        "help": "where the jobs run: processes = one after another in this process (split them between "
                "processes with --only / --only-folds); ray = each job a Ray task, concurrently (pip install "
                "'asp-gym[ray]')",
        "choices": BACKENDS})
    address: str | None = field(default=None, metadata={
        "help": "Ray cluster for --backend ray: HOST:PORT as printed by `ray start --head`, ray://HOST:PORT or "
                "auto (none: a local cluster of this machine's cores)"})
    job_cpus: int = field(default=1, metadata={
        "help": "CPUs each Ray task reserves (and its torch threads, unless --threads is given)"})


@dataclass(frozen=True)
class Job:
    """One cached job: its ``name`` (the cache file ``<out>/jobs/<name>.json``), the ``key`` its stored
    result must match to be reused, and ``fn()`` computing the result."""

    name: str
    key: dict
    fn: Callable[[], Any]


def _check(args) -> str:
    from experts.ray_backend import check_backend_args

    backend = getattr(args, "backend", "processes")
    cpus = getattr(args, "job_cpus", 1)
    try:
        check_backend_args(backend, getattr(args, "address", None))
    except ValueError as exc:
        raise SystemExit(f"--backend/--address: {exc}") from None
    if isinstance(cpus, bool) or not isinstance(cpus, int) or cpus < 1:
        raise SystemExit(f"--job-cpus {cpus!r}: use an integer >= 1")
    return backend


def _run_job(item: tuple[Callable[[], Any], int, str]) -> Any:
    """A Ray task: ``fn()`` with ``threads`` torch threads, in the driver's working directory ``cwd``
    when this node has it."""
    fn, threads, cwd = item
    if os.path.isdir(cwd):
        os.chdir(cwd)
    try:
        import torch
    except ImportError:  # pragma: no cover (the benchmarks need torch)
        pass
    else:
        torch.set_num_threads(int(threads))
    return fn()


def _send_by_value() -> None:
    """Pickle the benchmark modules (this one, ``_common``) by value, so that the cluster's nodes need only
    the installed packages, not this directory on their path (the running script is sent by value anyway)."""
    from ray import cloudpickle

    here = Path(__file__).resolve().parent
    for mod in list(sys.modules.values()):
        file = getattr(mod, "__file__", None)
        if file and mod.__name__ != "__main__" and Path(file).resolve().parent == here:
            cloudpickle.register_pickle_by_value(mod)


def run_jobs(args, jobs: Mapping[str, Callable[[], Any]],
             on_result: Callable[[str, Any], None] | None = None) -> dict[str, Any]:
    """Run independent jobs and return ``{name: result}`` (in the order of ``jobs``).

    ``on_result(name, result)`` is called in this process as soon as a job is done (store results there:
    a killed run then keeps every finished job). With ``args.backend == "ray"`` each job is a Ray task
    (:class:`JobArgs`); the functions must then be picklable by Ray's cloudpickle (closures are). An error
    of a job is raised here as itself; the other jobs in flight are cancelled.

    :param args: the script's arguments (``backend``, ``address``, ``job_cpus``, ``threads`` are read).
    :param jobs: name -> function of no arguments.
    :param on_result: called with each finished job's name and result, in this process.
    """
    backend = _check(args)
    names = list(jobs)
    results: dict[str, Any] = {}

    def done(name: str, result: Any) -> None:
        results[name] = result
        if on_result is not None:
            on_result(name, result)

    if backend == "processes" or not names:
        for name in names:
            done(name, jobs[name]())
        return results
    from experts.ray_backend import check_backend, map_unordered, ray_session

    address = getattr(args, "address", None)
    try:
        check_backend("ray", address)
    except (ValueError, ConnectionError) as exc:
        raise SystemExit(f"--address: {exc}") from None
    cpus = int(getattr(args, "job_cpus", 1))
    threads = getattr(args, "threads", None) or cpus
    with ray_session(address, keep_open=True):  # (one cluster for all of a script's batches of jobs)
        _send_by_value()
        print(f"running {len(names)} job(s) as Ray tasks ({cpus} CPU(s) each): {', '.join(names)}", flush=True)
        items = [(jobs[name], threads, os.getcwd()) for name in names]
        for i, result in map_unordered(_run_job, items, num_cpus=cpus):
            print(f"{names[i]}: done (Ray task)", flush=True)
            done(names[i], result)
    return {name: results[name] for name in names}


def cached_jobs(args, jobs: Sequence[Job]) -> dict[str, Any | None]:
    """:func:`_common.cached_job` for several independent jobs: ``{name: result}``, each result reused from
    ``<args.out>/jobs/<name>.json`` when stored with the same key, else computed and stored (atomically,
    by this process); ``args.only`` / ``args.report_only`` select what is computed here, and a job neither
    stored nor selected gives None. With ``--backend ray`` the jobs to compute run concurrently as Ray
    tasks (:func:`run_jobs`); with ``processes`` this is :func:`_common.cached_job` for each in turn.
    """
    if _check(args) == "processes":
        return {j.name: C.cached_job(args, j.name, j.key, j.fn) for j in jobs}
    out: dict[str, Any | None] = {}
    todo: dict[str, Callable[[], Any]] = {}
    keys: dict[str, Any] = {}
    selected = [x.strip() for x in getattr(args, "only", "").split(",") if x.strip()]
    for j in jobs:  # the reuse and selection rules of _common.cached_job
        path = Path(args.out) / "jobs" / f"{j.name}.json"
        keys[j.name] = C.job_key(j.key)
        stored = C.read_json(path)
        if stored is not None and stored.get("key") == keys[j.name]:
            print(f"{j.name}: reusing {path}", flush=True)
            out[j.name] = stored["result"]
        elif getattr(args, "report_only", False) or (selected and j.name not in selected):
            out[j.name] = None
        else:
            todo[j.name] = _plain(j.fn)

    def store(name: str, result: Any) -> None:
        C.write_json_atomic(Path(args.out) / "jobs" / f"{name}.json", {"key": keys[name], "result": result})

    out.update(run_jobs(args, todo, on_result=store))
    return {j.name: out[j.name] for j in jobs}


def _plain(fn: Callable[[], Any]) -> Callable[[], Any]:
    """``fn`` whose result is made JSON-plain where it is computed (what :func:`_common.cached_job` stores)."""
    return functools.partial(_call_plain, fn)


def _call_plain(fn: Callable[[], Any]) -> Any:
    return C.as_plain(fn())
