"""What a new user gets: ``agents.train_bc(records, epochs=15, seed=0)`` with no other option, per robot.

For each robot (``--robots``): generate an expert dataset of 3-7 part assemblies with that robot from the
generation config of a benchmark suite's split (``--suite`` / ``--split``, default ``flat-v0`` ``test``: its
seed is reserved for the suite, so the data share no assembly with the development datasets the defaults
were chosen on, e.g. ``runs/data/default20k`` of seed 0; with the split's own robot and size the records are
the split's), train on ``--train-assemblies`` of its feasible assemblies with the library defaults (the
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
    suite: str = field(default="flat-v0", metadata={"help": "the suite whose split's generation config (and "
                                                           "reserved seed) makes the data"})
    split: str = field(default="test", metadata={"help": "that split (its size, mix and seed; the robot is "
                                                        "each of --robots)"})
    num_assemblies: int | None = field(default=None, metadata={"help": "assemblies generated per robot (default: "
                                                                       "the split's size)"})
    train_assemblies: int = field(default=600, metadata={"help": "feasible assemblies to train on"})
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


def data_config(args: Args, robot: str):
    """``(generation config, number of assemblies)`` of the data for ``robot``: the suite split's config
    (its reserved seed, mix and shard size) with that robot."""
    import dataclasses

    from experts.suite_specs import get_suite

    split = get_suite(args.suite).split(args.split)
    num = split.num_assemblies if args.num_assemblies is None else args.num_assemblies
    return dataclasses.replace(split.config, robot=robot, workers=args.workers), num


def _data(args: Args, robot: str):
    """The feasible records of ``robot``'s dataset (generated into ``--out``, resumably) and its description."""
    import experts

    config, num = data_config(args, robot)
    path = Path(args.out) / f"data_{args.suite}_{args.split}_{robot}_{num}"
    experts.generate_dataset(path, num, config=config, resume=(path / "manifest.json").exists(), progress=False)
    return experts.load_dataset(path).feasible_only(), path, config.seed


def _train_and_measure(args: Args, train, test, robot: str, row: dict) -> None:
    """The defaults and (``--thesis``) the thesis network, trained on ``train`` and measured on ``test``, into
    ``row``."""
    import agents

    t1 = time.perf_counter()
    if args.validity_min_steps is None:
        pol = agents.train_bc(train, epochs=args.epochs, seed=args.seed)  # the defaults under test
    else:
        pol = agents.train_bc(train, epochs=args.epochs, seed=args.seed,
                              validity=agents.ValidityModelConfig(min_steps=args.validity_min_steps))
    row["default_train_seconds"] = time.perf_counter() - t1
    row["default_robot"] = pol.robot.name
    row["default"] = _measure(pol, test, robot)
    print(f"{robot}: defaults ({pol.config.variant}, head {pol.head}) top-1 replay "
          f"{row['default']['replay_success']:.4f}, invalid-action episodes "
          f"{row['default']['episodes']['invalid_rate']:.4f}", flush=True)
    if args.thesis:
        t2 = time.perf_counter()
        th = agents.train_bc(train, epochs=args.epochs, seed=args.seed, network="thesis", validity=False,
                             train=agents.TrainConfig.thesis())  # the thesis's reproduction
        row["thesis_train_seconds"] = time.perf_counter() - t2
        row["thesis"] = _measure(th, test, robot)
        print(f"{robot}: thesis network top-1 replay {row['thesis']['replay_success']:.4f}, "
              f"invalid-action episodes {row['thesis']['episodes']['invalid_rate']:.4f}", flush=True)


def run(args: Args) -> dict:
    C.setup(args.threads)
    runs = []
    for robot in args.robots:
        t0 = time.perf_counter()
        data, path, data_seed = _data(args, robot)
        t_gen = time.perf_counter() - t0
        if len(data) <= args.train_assemblies:
            raise SystemExit(f"{path}: only {len(data)} feasible assemblies; raise --num-assemblies or lower "
                             "--train-assemblies")
        frac = args.train_assemblies / len(data)
        train, test = data.split((frac, 1 - frac), seed=args.seed)
        if args.max_test:
            test = test[: args.max_test]
        row = {"robot": robot, "data_seed": data_seed, "data": f"{args.suite} {args.split} config, robot {robot}",
               "dataset": str(path), "generate_seconds": t_gen,
               "train_assemblies": len(train), "test_assemblies": len(test)}
        _train_and_measure(args, train, test, robot, row)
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
          f"One dataset per robot from the generation config of {args.suite} `{args.split}` (its reserved seed, "
          "so no assembly of the development datasets the defaults were chosen on; with the split's own robot "
          "the records are the split's); "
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
