"""Training speed where users wait (issue 23), before and after a change, in one run on one machine.

For each code tree (this checkout, and ``--before``, a git revision checked out as a worktree under ``--out``)
and each measurement, a fresh Python process imports that tree's packages (``PYTHONPATH``) and runs the same
public calls with their defaults; the trees alternate, ``--repeats`` times, so both see the same load. It
measures:

* env steps/s of ``agents.train_rl(algo, train, total_timesteps=--rl-steps, extractor=...)`` for
  MaskablePPO + graph, PPO + graph, DQN + graph and MaskablePPO + MLP: over the whole call (wall and process CPU
  seconds; the learner's set-up, the first rollout and the first sight of each training assembly included, the
  imports of PyG and SB3 not), and *steady*: over the second half of the call's env steps, from the first
  rollout start past half of them to the end (what a long run trains at);
* ``agents.train_bc(records)`` with its defaults on ``--bc-assemblies`` feasible assemblies: its wall
  seconds (network and validity model) and the network's training samples per second.

Prints and saves ``benchmarks/results/training_speed.{json,md}`` (``--quick``: ``training_speed_quick.*``).
The 1-minute load average is recorded next to every measurement, and so is a *calibration*: the milliseconds a
fixed single-threaded torch loop (matrix products and tanh) takes in a fresh process just before it. This
machine is a shared virtual one whose speed drifts by a third within minutes; the calibration shows that drift.

Run::

    .venv/bin/python -m benchmarks.training_speed --before 0ccf6d2
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/training_speed.py: run it from the repository root as "
                     "`python -m benchmarks.training_speed`") from None

ROOT = Path(__file__).resolve().parents[1]
ARMS = (("maskable_ppo", "graph"), ("ppo", "graph"), ("dqn", "graph"), ("maskable_ppo", "mlp"))
"""The RL arms of the issue: (algorithm, extractor)."""

_RL = """
import json, sys, time, experts, agents
a = json.loads(sys.argv[1])
train = list(experts.load_dataset(a["data"]).feasible_only())[: a["train"]]
train_rl = agents.train_rl  # (a lazy name: its first use imports PyG and SB3, which is no training)
from stable_baselines3.common.callbacks import BaseCallback
class Marks(BaseCallback):
    def _init_callback(self):
        self.marks = []
    def _on_rollout_start(self):
        self.marks.append((self.num_timesteps, time.perf_counter()))
    def _on_step(self):
        return True
w, c = time.perf_counter(), time.process_time()
marks = Marks()
pol = train_rl(a["algo"], train, total_timesteps=a["steps"], extractor=a["extractor"], seed=0, callback=marks)
end = time.perf_counter()
half = next(((n, t) for n, t in marks.marks if n >= a["steps"] // 2), marks.marks[-1])
print(json.dumps({"wall_s": end - w, "cpu_s": time.process_time() - c, "steps": a["steps"],
                  "steady_steps": pol.model.num_timesteps - half[0], "steady_s": end - half[1]}))
"""
_CALIBRATE = """
import json, time, torch
torch.set_num_threads(1)
a, x = torch.randn(512, 512), torch.randn(512, 7, 48)
w = time.perf_counter()
for _ in range(100):
    a @ a
for _ in range(500):
    torch.tanh(x)
print(json.dumps({"calibration_ms": (time.perf_counter() - w) * 1e3}))
"""
_BC = """
import json, sys, time, experts, agents
a = json.loads(sys.argv[1])
train = list(experts.load_dataset(a["data"]).feasible_only())[: a["n"]]
w = time.perf_counter()
pol = agents.train_bc(train)
i = pol.train_info
print(json.dumps({"wall_s": time.perf_counter() - w, "train_s": i["train_seconds"],
                  "samples": i["num_train_samples"], "epochs": len(i["history"])}))
"""


@dataclass
class Args:
    """What is measured.

    :param before: git revision of the code to compare against (empty: this checkout only).
    :param data: an expert dataset directory (empty: generate ``--generate`` assemblies under ``--out``).
    :param out: job directory (the generated dataset and the ``--before`` worktree).
    :param generate: assemblies generated when ``--data`` is empty (3-7 parts, the default mix).
    :param rl_steps: env steps per RL arm.
    :param rl_train: training assemblies of the RL episodes.
    :param bc_assemblies: feasible assemblies ``train_bc`` trains on (0: no train_bc measurement).
    :param repeats: alternations over the trees.
    :param results_dir: where the result files go (default benchmarks/results).
    :param quick: tiny budgets (smoke test).
    :param name: result files ``training_speed_<name>.*`` (another run beside the committed one).
    """

    before: str = ""
    data: str = ""
    out: str = "runs/training_speed"
    generate: int = 1500
    rl_steps: int = 20480
    rl_train: int = 1000
    bc_assemblies: int = 1200
    repeats: int = 1
    results_dir: str = ""
    quick: bool = False
    name: str = ""

    def __post_init__(self) -> None:
        if self.quick:
            self.generate, self.rl_steps, self.rl_train, self.bc_assemblies = 30, 64, 10, 12


def _trees(args: Args) -> dict[str, Path]:
    """``{"after": this checkout, "before": a worktree of --before}`` (the worktree made once)."""
    trees = {"after": ROOT}
    if args.before:
        path = Path(args.out).resolve() / f"tree-{args.before}"
        if not path.is_dir():
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), args.before],
                           check=True, capture_output=True, text=True)
        trees = {"before": path, **trees}
    return trees


def _measure(tree: Path, code: str, payload: dict) -> dict:
    """Run ``code`` in a fresh process on ``tree``'s packages; its last stdout line is the JSON result."""
    env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(payload)], cwd=tree, env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"training_speed: a measurement on {tree} failed:\n{proc.stderr[-2000:]}")
    return {**json.loads(proc.stdout.strip().splitlines()[-1]), "load_1min": os.getloadavg()[0]}


def _measure_calibrated(tree: Path, code: str, payload: dict) -> dict:
    """:func:`_measure`, with the calibration loop's milliseconds just before it."""
    return {**_measure(tree, _CALIBRATE, {}), **_measure(tree, code, payload)}


def run(args: Args) -> dict:
    data = args.data
    if not data:
        import experts

        data = str(Path(args.out) / f"data_{args.generate}_s0")
        experts.generate_dataset(data, args.generate, seed=0, workers=1, progress=False,
                                 resume=(Path(data) / "manifest.json").exists())
    data = str(Path(data).resolve())
    trees = _trees(args)
    rows: list[dict] = []
    for rep in range(args.repeats):
        for algo, extractor in ARMS:
            for name, tree in trees.items():
                r = _measure_calibrated(tree, _RL, {"data": data, "train": args.rl_train, "algo": algo,
                                                    "extractor": extractor, "steps": args.rl_steps})
                rows.append({"what": f"{algo} + {extractor}", "code": name, "repeat": rep, **r,
                             "steps_per_s": r["steps"] / r["wall_s"], "steps_per_cpu_s": r["steps"] / r["cpu_s"],
                             "steady_steps_per_s": r["steady_steps"] / r["steady_s"]})
                print(f"{rows[-1]['what']:>20} {name:>6}: {rows[-1]['steps_per_s']:.0f} env steps/s, steady "
                      f"{rows[-1]['steady_steps_per_s']:.0f} (calibration {r['calibration_ms']:.0f} ms)", flush=True)
        for name, tree in trees.items() if args.bc_assemblies else ():
            r = _measure_calibrated(tree, _BC, {"data": data, "n": args.bc_assemblies})
            rows.append({"what": "train_bc defaults", "code": name, "repeat": rep, **r,
                         "samples_per_s": r["samples"] * r["epochs"] / r["train_s"]})
            print(f"{'train_bc':>20} {name:>6}: {r['wall_s']:.0f} s", flush=True)
    return {"before": args.before or None, "trees": {k: os.path.relpath(v, ROOT) for k, v in trees.items()}, "rows": rows,
            "cpus": len(os.sched_getaffinity(0))}


def report(args: Args, res: dict):
    def cell(what: str, code: str, key: str, fmt: str) -> str:
        vals = [r[key] for r in res["rows"] if r["what"] == what and r["code"] == code]
        return " / ".join(fmt.format(v) for v in vals) if vals else "-"

    codes = list(res["trees"])
    whats = [f"{a} + {e}" for a, e in ARMS]
    rows = [[w, "env steps/s (wall; per CPU s)", *[f"{cell(w, c, 'steps_per_s', '{:,.0f}')} "
                                                  f"({cell(w, c, 'steps_per_cpu_s', '{:,.0f}')})" for c in codes]]
            for w in whats]
    rows += [[w, "steady env steps/s (wall, second half)", *[cell(w, c, "steady_steps_per_s", "{:,.0f}") for c in codes]]
             for w in whats]
    rows.append(["train_bc defaults", "seconds (samples/s)", *[f"{cell('train_bc defaults', c, 'wall_s', '{:.0f}')} "
                                                              f"({cell('train_bc defaults', c, 'samples_per_s', '{:,.0f}')})"
                                                              for c in codes]])
    def spread(code: str) -> str:
        vals = [r["calibration_ms"] for r in res["rows"] if r["code"] == code]
        return f"{min(vals):,.0f}-{max(vals):,.0f}" if vals else "-"

    rows.append(["every measurement", "calibration loop, ms, min-max (lower: a faster machine then)",
                 *[spread(c) for c in codes]])
    loads = [r["load_1min"] for r in res["rows"]]
    head = (f"Code before: `{res['before']}`; after: this checkout. Each figure one fresh process with the "
            f"tree's defaults, trees alternating ({args.repeats} repeat(s), values listed per repeat); "
            f"{args.rl_steps:,} env steps per RL arm on {args.rl_train:,} training assemblies, train_bc on "
            f"{args.bc_assemblies:,} (0: not measured); {res['cpus']} CPUs, 1-minute load average {min(loads):.1f}-{max(loads):.1f}.")
    md = "\n".join(["## Training speed, before and after", "", head, "",
                    C.md_table(["what", "figure", *codes], rows), ""])
    print(md)
    return md, None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.training_speed", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
