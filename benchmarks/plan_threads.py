"""Planning with one or two torch threads (issue 23), on an idle machine and next to one other CPU-bound process:
why :class:`agents.SearchConfig` ``plan_threads`` defaults to 1.

The default planner (``agents.train_bc`` defaults on ``--train`` feasible assemblies of the suite's train split, or
``--checkpoint``) plans ``--plans`` feasible assemblies of the val split per measurement, top-1 only
(``max_sequences=1``), each measurement the next ones (the validity model caches what it computed per assembly, so
an assembly is planned once), per condition: ``plan_threads=1``, and ``plan_threads=None`` with torch set to two
threads (what a caller got before). The thread counts alternate, ``--repeats`` times, in one process; the busy
condition runs a Python busy loop in a second process meanwhile. Recorded: wall milliseconds per plan.

Writes ``benchmarks/results/plan_threads.{json,md}``. Reproduce (on an otherwise idle machine)::

    .venv/bin/python -m benchmarks.plan_threads
    .venv/bin/python -m benchmarks.plan_threads --quick    # smoke test
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/plan_threads.py: run it from the repository root as "
                     "`python -m benchmarks.plan_threads`") from None

THREADS = (1, 2)
"""The torch thread counts compared."""


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    suite: str = field(default="flat-v0", metadata={"help": "benchmark suite (train and val splits)"})
    checkpoint: str = field(default="", metadata={"help": "a BC checkpoint (default: train_bc defaults on --train)"})
    train: int = field(default=600, metadata={"help": "feasible train assemblies of the default planner"})
    plans: int = field(default=64, metadata={"help": "feasible val assemblies planned per measurement"})
    repeats: int = field(default=3, metadata={"help": "alternations of the thread counts per load condition"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.train, self.plans, self.repeats = 30, 5, 1


def _policy(args: Args):
    import agents
    import experts

    if args.checkpoint:
        return agents.BCPolicy.load(args.checkpoint)
    train = list(experts.load_suite(args.suite, "train", progress=False).feasible_only())[: args.train]
    return agents.train_bc(train, seed=0, progress=False)


def _ms_per_plan(policy, items, threads: int) -> float:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    plan_threads = 1 if threads == 1 else None  # None: plan with the two threads torch was set to
    try:
        t0 = time.perf_counter()
        for a in items:
            policy.plan(a, max_sequences=1, plan_threads=plan_threads)
        return (time.perf_counter() - t0) / len(items) * 1e3
    finally:
        torch.set_num_threads(before)


def run(args: Args) -> dict:
    import experts

    policy = _policy(args)
    val = [r.assembly for r in experts.load_suite(args.suite, "val", progress=False).feasible_only()]
    need = args.plans * (2 * args.repeats * len(THREADS) + 1)
    if len(val) < need:
        raise SystemExit(f"--plans {args.plans} x --repeats {args.repeats}: needs {need} feasible val assemblies, "
                         f"{args.suite} has {len(val)}; lower --plans")
    chunks = iter(val[k: k + args.plans] for k in range(0, need, args.plans))
    _ms_per_plan(policy, next(chunks), 1)  # warm-up
    res: dict = {"plans": args.plans, "suite": args.suite, "ms_per_plan": {}}
    for cond in ("idle", "busy"):
        burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if cond == "busy" else None
        try:
            for _ in range(args.repeats):
                for th in THREADS:
                    ms = _ms_per_plan(policy, next(chunks), th)
                    res["ms_per_plan"].setdefault(cond, {}).setdefault(str(th), []).append(ms)
                    print(f"[plan_threads] {cond}, {th} thread(s): {ms:.2f} ms per plan", flush=True)
        finally:
            if burner is not None:
                burner.kill()
                burner.wait()
    return res


def report(args: Args, res: dict):
    rows = [[cond, f"{th} thread(s)", ", ".join(f"{v:.2f}" for v in vals), f"{statistics.median(vals):.2f}"]
            for cond, by in res["ms_per_plan"].items() for th, vals in by.items()]
    md = "\n".join([
        "# Planning with one or two torch threads", "",
        f"The default planner plans {res['plans']} feasible `{res['suite']}` val assemblies, top-1 only, per "
        f"measurement; {args.repeats} alternation(s) per condition; busy: a CPU-bound process beside it. "
        "1 thread: `SearchConfig(plan_threads=1)` (the default); 2: `plan_threads=None` with torch at two threads.",
        "", C.md_table(["load", "torch threads", "ms per plan, per repeat", "median"], rows), ""])
    print(md)
    return md, None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.plan_threads", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
