"""How long the main job takes (issue 23): ``asp-gym demo`` (what ``make demo`` runs once ``.venv`` exists) with its
defaults, from a fresh output directory (so the dataset is generated too), on an idle machine and next to one other
CPU-bound process.

Each run is one fresh subprocess ``asp-gym demo --out <scratch>/<run> --no-progress``; the busy case starts a Python
busy loop first (one core's worth of work, like a second user's job) and stops it after the demo. Recorded per run:
wall seconds, the demo's CPU seconds (its process and children, ``resource.getrusage``), and the load averages at
start and end. Targets (issue 23): at most 180 s idle, at most 300 s next to one busy process, on 2 cores.

Writes ``benchmarks/results/demo_time.{json,md}``. Reproduce (on an otherwise idle machine)::

    .venv/bin/python -m benchmarks.demo_time
    .venv/bin/python -m benchmarks.demo_time --quick    # smoke test: a tiny demo
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/demo_time.py: run it from the repository root as "
                     "`python -m benchmarks.demo_time`") from None

TARGETS_S = {"idle": 180.0, "busy": 300.0}
"""Issue 23's wall-clock targets of the demo on a 2-core machine."""


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    repeats: int = field(default=1, metadata={"help": "runs per condition"})
    conditions: str = field(default="idle,busy", metadata={"help": "comma list of idle / busy"})
    demo_args: str = field(default="", metadata={"help": "extra arguments of asp-gym demo (quick: a tiny demo)"})
    scratch: str = field(default="", metadata={"help": "where the demos write (default: a temporary directory)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        bad = sorted(set(self.conditions.split(",")) - set(TARGETS_S))
        if bad or self.repeats < 1:
            raise SystemExit(f"--conditions {self.conditions!r} / --repeats {self.repeats}: conditions are "
                             f"{', '.join(TARGETS_S)} and repeats at least 1")
        if self.quick:
            self.demo_args = self.demo_args or "--num-assemblies 30 --epochs 1 --no-gif"


def _busy() -> subprocess.Popen:
    """A CPU-bound process (a Python busy loop), as a second user's job."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _demo_command(out: Path, args: Args) -> list[str]:
    exe = Path(sys.executable).with_name("asp-gym")
    head = [str(exe)] if exe.exists() else [sys.executable, "-m", "agents.cli"]
    return [*head, "demo", "--out", str(out), "--no-progress", *args.demo_args.split()]


def one_run(out: Path, args: Args, busy: bool) -> dict:
    """Wall and CPU seconds of one fresh demo."""
    burner = _busy() if busy else None
    try:
        load0, before = os.getloadavg(), resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(_demo_command(out, args), capture_output=True, text=True,
                              env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        if burner is not None:
            burner.kill()
            burner.wait()
    if done.returncode != 0:
        raise RuntimeError(f"asp-gym demo failed ({done.returncode}): {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_seconds": wall, "cpu_seconds": cpu, "load_start": list(load0), "load_end": list(os.getloadavg()),
            "last_lines": done.stdout.strip().splitlines()[-3:]}


def run(args: Args) -> dict:
    scratch = Path(args.scratch) if args.scratch else Path(tempfile.mkdtemp(prefix="asp_gym-demo-time-"))
    res = {"cpu_count": os.cpu_count(), "runs": {}, "targets_s": TARGETS_S, "demo_args": args.demo_args}
    try:
        for cond in args.conditions.split(","):
            for k in range(args.repeats):
                out = scratch / f"{cond}{k}"
                shutil.rmtree(out, ignore_errors=True)  # fresh: the dataset is generated again
                r = one_run(out, args, busy=cond == "busy")
                print(f"[demo_time] {cond} run {k}: {r['wall_seconds']:.0f} s wall, {r['cpu_seconds']:.0f} s CPU",
                      flush=True)
                res["runs"].setdefault(cond, []).append(r)
    finally:
        if not args.scratch:
            shutil.rmtree(scratch, ignore_errors=True)
    return res


def report(args: Args, res: dict):
    rows = []
    for cond, runs in res["runs"].items():
        walls = [r["wall_seconds"] for r in runs]
        rows.append([cond, ", ".join(f"{w:.0f}" for w in walls),
                     ", ".join(f"{r['cpu_seconds']:.0f}" for r in runs), f"{TARGETS_S[cond]:.0f}",
                     "met" if max(walls) <= TARGETS_S[cond] else "not met",
                     "; ".join(f"{r['load_start'][0]:.1f} -> {r['load_end'][0]:.1f}" for r in runs)])
    lines = ["# The main job's wall time: `asp-gym demo` with its defaults", "",
             f"Fresh output directory per run (the dataset is generated too); {res['cpu_count']} CPUs; extra demo "
             f"arguments: `{res['demo_args'] or 'none'}`. Busy: one Python busy loop running beside the demo.", "",
             C.md_table(["condition", "wall [s]", "CPU [s]", "target [s]", "verdict", "load (1 min) start -> end"],
                        rows, align="lrrrll")]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.demo_time", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
