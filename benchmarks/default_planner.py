"""What a new user gets: ``agents.train_bc(records, epochs=15, seed=0)`` with no other option, per robot.

For each robot (``--robots``) and data seed: generate a fresh expert dataset of 3-7 part assemblies with
that robot, train on ``--train-assemblies`` of its feasible assemblies with the library defaults (the
relational network + the learned validity model, planning with head ``validity``), and measure on the
held-out feasible assemblies:

* the thesis's metrics (:func:`agents.evaluate_records`, all sequences), with the top-ranked plan of every
  assembly replayed through ``AssemblySeq-v0`` made with the same robot;
* the policy acting step by step in that env (:func:`agents.evaluate`): success, dead-end and invalid-action
  rates;
* for comparison, the thesis's network under the same budget (``network="thesis", validity=False``).

Writes ``benchmarks/results/default_planner.{json,md}``. Run (about 20 min on one core)::

    .venv/bin/python -m benchmarks.default_planner --threads 1
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/default_planner.py: run it from the repository root as "
                     "`python -m benchmarks.default_planner`") from None


@dataclass
class Args:
    robots: tuple[str, ...] = field(default=("iiwa7", "iiwa7_offset"), metadata={"help": "robots to test"})
    data_seeds: tuple[int, ...] = field(default=(0,), metadata={"help": "seeds of the generated datasets"})
    num_assemblies: int = field(default=1700, metadata={"help": "assemblies generated per dataset (default mix)"})
    train_assemblies: int = field(default=1200, metadata={"help": "feasible assemblies to train on"})
    max_test: int | None = field(default=None, metadata={"help": "cap on held-out feasible assemblies"})
    epochs: int = field(default=15, metadata={"help": "train_bc(epochs=...)"})
    seed: int = field(default=0, metadata={"help": "train_bc(seed=...)"})
    thesis: bool = field(default=True, metadata={"help": "also train the thesis network with the same budget"})
    out: str = field(default="runs/default_planner", metadata={"help": "datasets and checkpoints"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    threads: int | None = field(default=1, metadata={"help": "torch threads"})
    workers: int = field(default=1, metadata={"help": "dataset generation processes"})
    validity_min_steps: int | None = field(default=None, metadata={"help": "smoke tests only: fewer optimiser "
                                                                           "steps of the validity model (default: "
                                                                           "the library default)"})


def _measure(pol, test, robot: str) -> dict:
    import gymnasium as gym

    import asp_gym  # noqa: F401
    from agents import evaluate, evaluate_records

    env = gym.make("AssemblySeq-v0", max_parts=7, robot=robot)
    rep = evaluate_records(pol, test, replay="env", env=env)
    ep = evaluate(pol, env, assemblies=[r.assembly for r in test], seed=0)
    env.close()
    return {"variant": pol.config.variant, "head": pol.head, "threshold": pol.threshold,
            "parameters": pol.model.num_parameters(), "has_validity_model": pol.validity is not None,
            "replay_success": rep.replay_success, "seq_auc_macro": rep.seq_auc_macro,
            "step_auc_macro": rep.step_auc_macro,
            "by_size": {n: {"num_assemblies": d["num_assemblies"], "replay_success": d["replay_success"],
                            "seq_auc": d["seq_auc"], "plan_ms_median": d["plan_ms_median"]}
                        for n, d in rep.by_size.items()},
            "episodes": {"episodes": ep.episodes, "success_rate": ep.success_rate,
                         "invalid_rate": ep.invalid_rate, "dead_end_rate": ep.dead_end_rate,
                         "failures": ep.failures}}


def run(args: Args) -> dict:
    import agents
    import experts

    C.setup(args.threads)
    runs = []
    for robot in args.robots:
        for ds in args.data_seeds:
            path = Path(args.out) / f"data_{robot}_{args.num_assemblies}_s{ds}"
            t0 = time.perf_counter()
            resume = (path / "manifest.json").exists()
            experts.generate_dataset(path, args.num_assemblies, seed=ds, robot=robot, workers=args.workers,
                                     resume=resume, progress=False)
            data = experts.load_dataset(path).feasible_only()
            t_gen = time.perf_counter() - t0
            if len(data) <= args.train_assemblies:
                raise SystemExit(f"{path}: only {len(data)} feasible assemblies; raise --num-assemblies")
            frac = args.train_assemblies / len(data)
            train, test = data.split((frac, 1 - frac), seed=ds)
            if args.max_test:
                test = test[: args.max_test]
            row = {"robot": robot, "data_seed": ds, "dataset": str(path), "generate_seconds": t_gen,
                   "train_assemblies": len(train), "test_assemblies": len(test)}
            t1 = time.perf_counter()
            if args.validity_min_steps is None:
                pol = agents.train_bc(train, epochs=args.epochs, seed=args.seed)  # the defaults under test
            else:
                pol = agents.train_bc(train, epochs=args.epochs, seed=args.seed,
                                      validity=agents.ValidityModelConfig(min_steps=args.validity_min_steps))
            row["default_train_seconds"] = time.perf_counter() - t1
            row["default_robot"] = pol.robot.name
            row["default"] = _measure(pol, test, robot)
            print(f"{robot} seed {ds}: defaults ({pol.config.variant}, head {pol.head}) top-1 replay "
                  f"{row['default']['replay_success']:.4f}, invalid-action episodes "
                  f"{row['default']['episodes']['invalid_rate']:.4f}", flush=True)
            if args.thesis:
                t2 = time.perf_counter()
                th = agents.train_bc(train, epochs=args.epochs, seed=args.seed, network="thesis", validity=False)
                row["thesis_train_seconds"] = time.perf_counter() - t2
                row["thesis"] = _measure(th, test, robot)
                print(f"{robot} seed {ds}: thesis network top-1 replay {row['thesis']['replay_success']:.4f}, "
                      f"invalid-action episodes {row['thesis']['episodes']['invalid_rate']:.4f}", flush=True)
            runs.append(row)
    return {"runs": runs}


def report(args: Args, res: dict) -> str:
    rows = []
    for r in res["runs"]:
        for key, label in (("default", "`train_bc(records, epochs=15, seed=0)` (defaults)"),
                           ("thesis", "`network=\"thesis\", validity=False`")):
            if key not in r:
                continue
            d = r[key]
            name = f"{d['variant']} network" + (" + learned validity model" if d["has_validity_model"] else "")
            rows.append([r["robot"], r["data_seed"], label, name, d["head"], r["train_assemblies"],
                         r["test_assemblies"], d["replay_success"], d["seq_auc_macro"], d["episodes"]["success_rate"],
                         d["episodes"]["invalid_rate"], d["episodes"]["dead_end_rate"],
                         r[f"{key}_train_seconds"]])
    md = ("## What `agents.train_bc` gives with its defaults\n\n"
          f"Fresh datasets of {args.num_assemblies} assemblies (3-7 parts, the default mix) per robot and seed; "
          f"training on {args.train_assemblies} feasible ones with `epochs={args.epochs}, seed={args.seed}` and "
          "nothing else; evaluated on the held-out feasible assemblies of the same dataset. 'top-1 replay' = the "
          "top-ranked plan replayed through AssemblySeq-v0 with the same robot; the episode columns are "
          "`agents.evaluate` (the policy acting step by step).\n\n"
          + C.md_table(["robot", "data seed", "call", "model", "head", "train", "test", "top-1 replay",
                        "seq AUC (macro)", "episode success", "invalid action", "dead end", "train s"], rows)
          + "\n\nThe defaults plan with the learned validity model: validity in this simulator is pairwise and "
          "state-independent by construction (a fixed descent per grasp variant), and the model is given the "
          "grasp set and composes its per-grasp reachability and per-pair collision predictions exactly for "
          "every state, so it is exact up to the error of those facts. The thesis network must learn the "
          "expert's action sets directly and does not fit this environment (benchmarks/ablations.py).\n")
    per_size = []
    for r in res["runs"]:
        for key in ("default", "thesis"):
            if key in r:
                for n, d in sorted(r[key]["by_size"].items(), key=lambda kv: int(kv[0])):
                    per_size.append([r["robot"], r["data_seed"], f"{r[key]['variant']} ({r[key]['head']})", n,
                                     d["num_assemblies"], d["replay_success"], d["seq_auc"], d["plan_ms_median"]])
    md += "\n### Per assembly size\n\n" + C.md_table(
        ["robot", "data seed", "model (head)", "parts", "test assemblies", "top-1 replay", "seq AUC",
         "plan ms (median)"], per_size) + "\n"
    return md


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    md = report(args, res)
    C.write_outputs("default_planner", args, C.as_plain(res), md, None,
                    C.command_line("benchmarks.default_planner", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
