"""Dataset generation on the process backend and on the Ray backend, on one machine; projection to a cluster.

Measures, back to back so that both backends see the same load (the runs alternate, ``--repeats`` each):

1. generation throughput of ``asp-gym generate --workers W`` (3-7 part mix, shards of ``--shard-size``):
   the process backend; the Ray backend joining a running local Ray cluster (``--backend ray --address``,
   the cluster started once by this script with ``W`` CPUs); and, with ``--own-cluster``, the Ray backend
   starting and stopping a cluster of its own (no address). Every run is a fresh CLI process, so each
   pays for starting its workers; the time reported is the generation call's own (``elapsed_s``). Every
   run's dataset is checked to be byte-identical (sha256 of every shard and the manifest);
2. the Ray overhead per task: the round trip of a no-op task through ``experts.ray_backend.map_unordered``
   (``W`` in flight), and the extra wall time per shard of the Ray runs over the process runs;
3. for a projection to many cores: the labelling time of a 15-part assembly (one process, the natural
   mix), and the driver's serial cost per shard of a 1M-assembly dataset (writing the shard's bytes and
   the manifest with 4,000 entries), which bounds how many cores one driver can keep busy.

Writes ``benchmarks/results/generation_backends.{json,md}`` (``--quick``: ``generation_backends_quick.*``;
``--results-dir`` redirects them). The committed numbers::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.generation_backends --own-cluster --repeats 5
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/generation_backends.py: run it from the repository root as "
                     "`python -m benchmarks.generation_backends`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    num: int = 2000
    """assemblies per generation run (3-7 part mix)"""
    num_small: int = 500
    """assemblies of the shorter runs (with ``num``: the start-up cost and the steady-state rate; 0: none)"""
    shard_size: int = 50
    """records per shard (= per task)"""
    workers: int = 2
    """workers (processes, or concurrent Ray tasks)"""
    repeats: int = 3
    """runs per backend, alternating"""
    own_cluster: bool = False
    """also time the Ray backend starting a local cluster of its own per run"""
    noop_tasks: int = 400
    """no-op Ray tasks timed for the overhead per task"""
    parts_15: int = 60
    """15-part assemblies labelled for the projection"""
    projection_assemblies: int = 1_000_000
    """assemblies of the projected dataset"""
    projection_shard_size: int = 250
    """shard size of the projected dataset (the default)"""
    seed: int = 0
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""

    def __post_init__(self) -> None:
        if self.quick:
            self.num, self.num_small, self.shard_size, self.repeats = 40, 0, 10, 1
            self.noop_tasks, self.parts_15, self.projection_assemblies = 20, 2, 10_000


def _digests(path: Path) -> dict[str, str]:
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(path.iterdir()) if f.is_file()}


def _generate(args: Args, path: Path, num: int, backend: str, address: str | None) -> dict:
    """One ``asp-gym generate`` run in a fresh process; its own elapsed time (from its summary line)."""
    cmd = [sys.executable, "-m", "experts.cli", "generate", str(path), "--num", str(num), "--shard-size",
           str(args.shard_size), "--workers", str(args.workers), "--seed", str(args.seed), "--backend", backend,
           "--no-progress"] + (["--address", address] if address else [])
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, MUJOCO_GL="egl"))
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    m = re.search(r"this run: (\d+) shards in ([\d.]+) s", proc.stdout)
    if m is None:
        raise SystemExit(f"unexpected output of {' '.join(cmd)}: {proc.stdout[-500:]}")
    return {"elapsed_s": float(m.group(2)), "process_s": wall, "shards": int(m.group(1)), "load_1min": load,
            "digests": _digests(path)}


def _label_15(args: Args, tmp: Path) -> dict:
    """Labelling time per 15-part assembly, one process, the natural mix."""
    import experts

    cfg = experts.GenerationConfig(infeasible_fraction=None, min_parts=15, max_parts=15, workers=1,
                                   shard_size=max(1, args.parts_15), seed=args.seed)
    experts.generate_dataset(tmp / "warm-up", 2, cfg, seed=args.seed + 1, progress=False)  # imports, MuJoCo
    load = os.getloadavg()[0]
    cpu0 = time.process_time()
    res = experts.generate_dataset(tmp / "p15", args.parts_15, cfg, progress=False)
    cpu = time.process_time() - cpu0
    size = sum(f.stat().st_size for f in (tmp / "p15").glob("shard-*"))
    return {"assemblies": res.draws, "seconds": res.elapsed_s, "ms_per_assembly": 1000 * res.elapsed_s / res.draws,
            "cpu_ms_per_assembly": 1000 * cpu / res.draws,
            "feasible_share": res.num_feasible / res.num_records, "shard_bytes_per_record": size / res.num_records,
            "load_1min": load}


def _driver_cost(args: Args, label: dict, tmp: Path) -> dict:
    """The driver's serial work per shard for the projected dataset: the shard's bytes written atomically
    and the manifest rewritten with every shard's entry (as experts.generate does after each shard)."""
    from experts.generate import _atomic_write, _write_manifest  # the driver's own two writes

    n_shards = -(-args.projection_assemblies // args.projection_shard_size)
    entry = json.loads((tmp / "p15" / "manifest.json").read_text())["shards"][0]
    manifest = json.loads((tmp / "p15" / "manifest.json").read_text())
    manifest["num_shards"] = n_shards
    manifest["shards"] = [dict(entry, index=i, file=f"shard-{i:05d}.jsonl.gz") for i in range(n_shards)]
    data = os.urandom(int(label["shard_bytes_per_record"] * args.projection_shard_size))
    out = tmp / "driver"
    out.mkdir()
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        _atomic_write(out / "shard-00000.jsonl.gz", data)
        _write_manifest(out, manifest)
        times.append(time.perf_counter() - t0)
    return {"shards": n_shards, "shard_bytes": len(data), "manifest_bytes": (out / "manifest.json").stat().st_size,
            "ms_per_shard_last": 1000 * statistics.median(times),
            "ms_per_shard_mean": 1000 * statistics.median(times) / 2}  # the manifest grows linearly from 0


def run(args: Args) -> dict:
    """Start (or join) a local Ray cluster, time the backends, the Ray overhead and the projection's inputs."""
    import ray

    tmp = Path(tempfile.mkdtemp(prefix="generation_backends-"))
    try:
        started = not ray.is_initialized()  # (a test's session is reused)
        t0 = time.perf_counter()
        if started:
            ray.init(address="local", num_cpus=args.workers, include_dashboard=False, logging_level="WARNING")
        start_s = time.perf_counter() - t0 if started else None
        noop_s = _noop_seconds(args)
        runs = _backend_runs(args, tmp, own_cluster=args.own_cluster and started)
        if started:
            ray.shutdown()
        label = _label_15(args, tmp)
        driver = _driver_cost(args, label, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"num": args.num, "shard_size": args.shard_size, "tasks": -(-args.num // args.shard_size),
            "workers": args.workers, "ray_start_s": start_s, "noop_tasks": args.noop_tasks, "noop_s": noop_s,
            "overhead_ms_per_task": 1000 * noop_s * args.workers / args.noop_tasks,
            "runs": runs, "summary": _summary(args, runs), "label_15": label, "driver": driver,
            "projection": _projection(args, label, driver, noop_s), "load_1min_end": os.getloadavg()[0]}


def _noop_seconds(args: Args) -> float:
    """Wall time of ``args.noop_tasks`` no-op tasks through ``map_unordered``, ``args.workers`` in flight (the
    workers warmed first), on the running Ray cluster."""
    from experts.ray_backend import map_unordered

    def _noop(x: int) -> int:  # (local: sent by value, so the workers need not import this script)
        return x

    list(map_unordered(_noop, range(2 * args.workers), max_in_flight=args.workers))  # warm the workers
    t0 = time.perf_counter()
    list(map_unordered(_noop, range(args.noop_tasks), max_in_flight=args.workers))
    return time.perf_counter() - t0


def _backend_runs(args: Args, tmp: Path, own_cluster: bool) -> dict[str, dict[int, list[dict]]]:
    """``{backend: {assemblies: [run, ...]}}``: the generation runs, alternating between the backends
    (``own_cluster``: also Ray starting a cluster of its own, while the running one is stopped), each
    run's bytes compared with the first run of its size."""
    import ray

    address = ray.get_runtime_context().gcs_address
    modes = [("processes", "processes", None), ("ray, running cluster", "ray", address)]
    if own_cluster:
        modes.append(("ray, own cluster per run", "ray", None))
    sizes = (args.num_small, args.num) if args.num_small else (args.num,)
    runs: dict[str, dict[int, list[dict]]] = {m[0]: {n: [] for n in sizes} for m in modes}
    reference: dict[int, dict] = {}
    for r in range(args.repeats):
        for n in sizes:
            for i, (name, backend, addr) in enumerate(modes):
                own = backend == "ray" and addr is None
                if own:
                    ray.shutdown()  # one local cluster at a time: ours stops while the run starts its own
                path = tmp / f"run-{r}-{n}-{i}"
                got = _generate(args, path, n, backend, addr)
                if own:
                    ray.init(address="local", num_cpus=args.workers, include_dashboard=False,
                             logging_level="WARNING")
                    modes[1] = ("ray, running cluster", "ray", ray.get_runtime_context().gcs_address)
                shutil.rmtree(path)
                digests = got.pop("digests")
                got["identical_bytes"] = digests == reference.setdefault(n, digests)
                runs[name][n].append(got)
                print(f"{name}, {n} assemblies: {n / got['elapsed_s']:.0f} assemblies/s ({got['elapsed_s']:.2f} s, "
                      f"load {got['load_1min']:.1f})", flush=True)
    return runs


def _summary(args: Args, runs: dict[str, dict[int, list[dict]]]) -> dict[str, dict]:
    """Per backend: the median time, the steady-state rate (between the two sizes) and the start-up, and all
    of these relative to the process backend."""
    summary = {}
    for name, by_n in runs.items():
        big = statistics.median(r["elapsed_s"] for r in by_n[args.num])
        small = statistics.median(r["elapsed_s"] for r in by_n[args.num_small]) if args.num_small else None
        # steady state: the rate between the two sizes, where the start-up cancels (None without two sizes)
        rate = (args.num - args.num_small) / (big - small) if small is not None and big > small else None
        summary[name] = {"median_elapsed_s": big, "assemblies_per_s": args.num / big,
                         "elapsed_range_s": [min(r["elapsed_s"] for r in by_n[args.num]),
                                             max(r["elapsed_s"] for r in by_n[args.num])],
                         "median_elapsed_small_s": small, "steady_assemblies_per_s": rate,
                         "startup_s": None if rate is None else big - args.num / rate,
                         "identical_bytes": all(r["identical_bytes"] for rs in by_n.values() for r in rs)}
    base = summary["processes"]
    for s in summary.values():
        s["relative_throughput"] = base["median_elapsed_s"] / s["median_elapsed_s"]
        steady = s["steady_assemblies_per_s"] is not None and base["steady_assemblies_per_s"] is not None
        s["relative_steady_throughput"] = (s["steady_assemblies_per_s"] / base["steady_assemblies_per_s"]
                                           if steady else None)
        # extra wall time per task and worker slot, in the steady state
        s["extra_s_per_task"] = ((1 / s["steady_assemblies_per_s"] - 1 / base["steady_assemblies_per_s"])
                                 * args.shard_size * args.workers if steady else None)
    return summary


def _projection(args: Args, label: dict, driver: dict, noop_s: float) -> list[dict]:
    """The projected hours of the ``args.projection_assemblies``-assembly dataset on 1 to 512 free cores."""
    t15 = label["cpu_ms_per_assembly"] / 1000  # per core of its own (wall time here depends on the load)
    proj = []
    for cores in (1, 2, 8, 32, 128, 512):
        compute_h = args.projection_assemblies * t15 / cores / 3600
        per_task = noop_s * args.workers / args.noop_tasks
        overhead_h = driver["shards"] * per_task / cores / 3600
        driver_h = driver["shards"] * driver["ms_per_shard_mean"] / 1000 / 3600
        proj.append({"cores": cores, "compute_h": compute_h, "ray_overhead_h": overhead_h,
                     "driver_serial_h": driver_h, "hours": max(compute_h + overhead_h, driver_h)})
    return proj


def _range(runs: list[dict]) -> list[float]:
    return [min(r["elapsed_s"] for r in runs), max(r["elapsed_s"] for r in runs)]


def _num(x: float | None, fmt: str, scale: float = 1.0) -> str:
    return "-" if x is None else format(x * scale, fmt)


def report(args: Args, res: dict) -> str:
    lines = ["## Dataset generation: process backend vs Ray backend (one machine)", ""]
    loads = [r["load_1min"] for by_n in res["runs"].values() for rs in by_n.values() for r in rs]
    lines.append(f"{res['num']:,} assemblies of the 3-7 mix in {res['tasks']} shards of {res['shard_size']} (one task "
                 f"each; also {args.num_small:,} for the start-up cost), {res['workers']} workers, {os.cpu_count()} "
                 f"cores; {args.repeats} run(s) per backend and size, alternating, each a fresh `asp-gym generate` "
                 f"process; medians. 1-minute load average at the runs' starts: {min(loads):.1f}-{max(loads):.1f} "
                 "(other work on the machine). Steady state: the rate between the two sizes, where the start-up "
                 "(workers importing MuJoCo, joining or starting Ray) cancels.")
    rows = []
    for name, s in res["summary"].items():
        lo, hi = s.get("elapsed_range_s") or _range(res["runs"][name][str(res["num"])])
        rows.append([name, f"{s['assemblies_per_s']:.0f}", f"{s['median_elapsed_s']:.1f} ({lo:.1f}-{hi:.1f})",
                     f"{100 * s['relative_throughput']:.0f}%", _num(s["steady_assemblies_per_s"], ".0f"),
                     _num(s["relative_steady_throughput"], ".0%"), _num(s["startup_s"], ".1f"),
                     _num(s["extra_s_per_task"], "+.0f", 1000), "yes" if s["identical_bytes"] else "NO"])
    lines += ["", C.md_table(["backend", f"assemblies/s ({res['num']:,})", "time [s] (range)", "vs processes",
                              "steady assemblies/s", "steady vs processes", "start-up [s]",
                              "extra per task, steady [ms]", "identical bytes"], rows, align="lrrrrrrrl")]
    lines += ["", f"Ray overhead per task: {res['overhead_ms_per_task']:.2f} ms (a no-op task's round trip through "
              f"`experts.ray_backend.map_unordered`, {res['workers']} in flight, {res['noop_tasks']} tasks). Starting "
              f"a local {res['workers']}-CPU Ray cluster: {_num(res['ray_start_s'], '.1f')} s (paid per run without "
              "`--address`). The ranges show how much runs of one backend vary under the machine's load; the "
              "steady-state figures subtract two such medians and vary more.", ""]
    lab, drv = res["label_15"], res["driver"]
    lines += [f"### Projection: {args.projection_assemblies:,} assemblies of 15 parts", "",
              f"Labelling a 15-part assembly (validity table + exact search, natural mix, one process): "
              f"{lab['cpu_ms_per_assembly']:.1f} ms of CPU time ({lab['ms_per_assembly']:.1f} ms wall time at load "
              f"{lab['load_1min']:.1f}; {lab['assemblies']} assemblies, after a warm-up; "
              f"{100 * lab['feasible_share']:.0f}% of them feasible). The driver writes each shard and the manifest: "
              f"{drv['ms_per_shard_mean']:.1f} ms per shard on average over the {drv['shards']:,} shards of "
              f"{args.projection_shard_size} ({drv['ms_per_shard_last']:.1f} ms for the last, when the manifest is "
              f"{drv['manifest_bytes'] / 1e6:.1f} MB), serial. Projected wall time on N free cores (CPU time per "
              "assembly x assemblies / N + Ray overhead per task x tasks / N, at least the driver's serial "
              "writes):", "",
              C.md_table(["cores", "compute [h]", "Ray overhead [h]", "driver, serial [h]", "projected [h]"],
                         [[p["cores"], f"{p['compute_h']:.2f}", f"{p['ray_overhead_h']:.4f}",
                           f"{p['driver_serial_h']:.3f}", f"{p['hours']:.2f}"] for p in res["projection"]],
                         align="r" * 5)]
    lines += ["", "Natural-mix draws: with a quota of feasible assemblies (15 parts are rarely feasible by "
              "chance) the time scales with the draws needed per kept assembly."]
    return "\n".join(lines)


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.generation_backends", Args, argv, __doc__.split("\n\n")[0], run,
                           lambda args, res: (report(args, res), None))


if __name__ == "__main__":
    main()
