"""Speed of the 3D level on one core: building tables, labelling with the expert, stepping the env.

Measures, in one process (run it pinned to one core, ``taskset -c 0``), for natural ``AssemblySeq3D-v0``
assemblies (:class:`asp_gym.generator3d.FrameGenerator`):

* the time to build a validity table (:meth:`asp_gym.sim.checker3d.FramesChecker.table`: IK and collision checks
  of every full motion in MuJoCo, plus the analytic stability facts) per size, with a checker reused across
  assemblies as the expert and the env use it (target: at most 25 ms at 7 parts);
* the expert's labelling rate on the 3-7 mix, table plus exact search (target: at least 50 assemblies/s);
* env steps per second on stored tables (records that carry their tables, so no MuJoCo runs at reset), with
  the masked-random policy, for the raw env and for ``gym.make`` (target: at least 20,000 steps/s).

Times are wall-clock (the targets' measure) and, next to them, the process's CPU time: on a machine shared with
other jobs the wall time also counts the waits for the core, the CPU time much less so. The load averages at the
start and end of the run are recorded with the figures.

Writes ``benchmarks/results/frames3d_speed.{json,md}``.

Reproduce::

    MUJOCO_GL=egl taskset -c 0 .venv/bin/python -m benchmarks.frames3d_speed            # full run
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.frames3d_speed --quick                 # smoke test

Before / after a change of the checker, in one time window: run this script (a copy) in a tree of the old code
with ``--name baseline --code "<which>"``, then here, one after the other.
"""

from __future__ import annotations

import os
import statistics
import time
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/frames3d_speed.py: run it from the repository root as "
                     "`python -m benchmarks.frames3d_speed`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    sizes: tuple[int, ...] = (3, 5, 7, 9, 12, 15)
    """sizes of the table timing"""
    per_size: int = 30
    """assemblies per size"""
    mix: int = 300
    """assemblies of the 3-7 mix for the labelling rate"""
    steps: int = 100_000
    """env steps of the step-rate measurement"""
    hold_budget: int = 1
    robot: str = "iiwa7"
    seed: int = 0
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    name: str = ""
    """suffix of the result files (``frames3d_speed_<name>``), e.g. ``baseline``"""
    code: str = ""
    """the code measured, when it is not this checkout's (written into the results), e.g. an older commit's tree"""
    quick: bool = False
    """tiny budget (smoke test)"""

    def __post_init__(self) -> None:
        if self.quick:
            self.sizes, self.per_size, self.mix, self.steps = (3, 7), 2, 6, 2_000


def _tables(args: Args) -> dict:
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.checker3d import FramesChecker

    checker = FramesChecker(args.robot)
    warm = FrameGenerator(min_parts=3, max_parts=3).sample(np.random.default_rng(12345))
    checker.table(warm, hold_budget=args.hold_budget)  # compile the scenes once, like a reused checker
    out = {}
    for n in args.sizes:
        gen, rng = FrameGenerator(min_parts=n, max_parts=n), np.random.default_rng([args.seed, n])
        ms, cpu = [], []
        for _ in range(args.per_size):
            a = gen.sample(rng)
            t0, c0 = time.perf_counter(), time.process_time()
            checker.table(a, hold_budget=args.hold_budget)
            ms.append(1e3 * (time.perf_counter() - t0))
            cpu.append(1e3 * (time.process_time() - c0))
        out[str(n)] = {"mean_ms": statistics.fmean(ms), "median_ms": statistics.median(ms), "max_ms": max(ms),
                       "cpu_mean_ms": statistics.fmean(cpu), "cpu_median_ms": statistics.median(cpu)}
        print(f"[frames3d_speed] table {n} parts: {out[str(n)]['mean_ms']:.1f} ms mean "
              f"({out[str(n)]['cpu_mean_ms']:.1f} ms CPU)", flush=True)
    return out


def _labelling(args: Args) -> tuple[dict, list]:
    import experts
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.checker3d import FramesChecker

    checker = FramesChecker(args.robot)
    gen, rng = FrameGenerator(min_parts=3, max_parts=7), np.random.default_rng([args.seed, 99])
    assemblies = [gen.sample(rng) for _ in range(args.mix)]
    checker.table(assemblies[0], hold_budget=args.hold_budget)
    t_table = t_search = 0.0
    items = []
    c0 = time.process_time()
    for a in assemblies:
        t0 = time.perf_counter()
        table = checker.table(a, hold_budget=args.hold_budget)
        t1 = time.perf_counter()
        experts.solve_table(table)
        t2 = time.perf_counter()
        t_table, t_search = t_table + t1 - t0, t_search + t2 - t1
        items.append((a, table))
    cpu = time.process_time() - c0
    n = len(assemblies)
    res = {"assemblies": n, "rate_per_s": n / (t_table + t_search), "table_ms_mean": 1e3 * t_table / n,
           "search_ms_mean": 1e3 * t_search / n, "cpu_rate_per_s": n / cpu}
    print(f"[frames3d_speed] labelling 3-7 mix: {res['rate_per_s']:.1f} assemblies/s "
          f"({res['cpu_rate_per_s']:.1f} per CPU second)", flush=True)
    return res, items


def _step_rate(args: Args, items: list) -> dict:
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the envs)
    from asp_gym.episodes import PooledAssembly

    records = [PooledAssembly(a, t) for a, t in items]
    out = {}
    for name, env in (("raw", gym.make("AssemblySeq3D-v0", assemblies=records).unwrapped),
                      ("gym.make", gym.make("AssemblySeq3D-v0", assemblies=records))):
        rng = np.random.default_rng(args.seed)
        _, info = env.reset(seed=args.seed)
        t0 = time.perf_counter()
        for _ in range(args.steps):
            valid = np.flatnonzero(info["action_mask"])
            a = int(valid[rng.integers(len(valid))]) if len(valid) else 0
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                _, info = env.reset()
        out[name] = args.steps / (time.perf_counter() - t0)
        print(f"[frames3d_speed] env steps/s ({name}): {out[name]:,.0f}", flush=True)
    return out


def run(args: Args) -> dict:
    load = [round(v, 2) for v in os.getloadavg()]
    tables = _tables(args)
    labelling, items = _labelling(args)
    steps = _step_rate(args, items)
    return {"table": tables, "labelling": labelling, "env_steps_per_s": steps,
            "load_average_1_5_15_min": {"start": load, "end": [round(v, 2) for v in os.getloadavg()]}}


def report(args: Args, res: dict):
    rows = [[n, f"{d['mean_ms']:.1f}", f"{d['median_ms']:.1f}", f"{d['max_ms']:.1f}", f"{d['cpu_mean_ms']:.1f}"]
            for n, d in res["table"].items()]
    lab, env, load = res["labelling"], res["env_steps_per_s"], res["load_average_1_5_15_min"]
    lines = [
        "# Speed of the 3D level (one core)",
        "",
        f"Natural `AssemblySeq3D-v0` assemblies, seed {args.seed}, robot {args.robot}, hold budget {args.hold_budget}.",
        *([f"Code measured: {args.code}.", ""] if args.code else [""]),
        "Validity table (MuJoCo full motions + stability facts), checker reused:",
        "",
        C.md_table(["parts", "mean [ms]", "median [ms]", "max [ms]", "CPU mean [ms]"], rows, align="rrrrr"),
        "",
        f"Expert labelling on the 3-7 mix ({lab['assemblies']} assemblies): **{lab['rate_per_s']:.1f} assemblies/s** "
        f"(table {lab['table_ms_mean']:.1f} ms + exact search {lab['search_ms_mean']:.2f} ms per assembly); "
        f"{lab['cpu_rate_per_s']:.1f} assemblies per CPU second.",
        "",
        f"Env steps on stored tables, masked-random policy: **{env['raw']:,.0f} steps/s** raw, "
        f"{env['gym.make']:,.0f} steps/s through `gym.make`'s wrappers.",
        "",
        "Targets (issue 20): 7-part table <= 25 ms, labelling >= 50 assemblies/s, >= 20,000 steps/s.",
        "",
        f"Load averages (1, 5, 15 min) at the start {load['start']}, at the end {load['end']} (2 cores).",
    ]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.frames3d_speed", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
