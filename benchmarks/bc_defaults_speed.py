"""train_bc's defaults before and after issue 23's speed-up, on the same assemblies: the time and what is learned.

Both arms run in this checkout, one after the other in one process, on the same feasible training assemblies
(the first ``--assemblies`` of the suite's ``--train-split``, as ``benchmarks/training_speed.py`` takes them):

* ``before``: the defaults up to session 11 (:meth:`agents.TrainConfig.thesis`,
  :meth:`agents.ValidityModelConfig.long_fit`): 33
  epochs at the thesis's constant learning rate, batches of 256, patience 5; the validity model fitted with at
  least 4,000 optimiser steps at a peak rate of 0.002;
* ``after``: ``agents.train_bc(records)`` with today's defaults (:class:`agents.TrainConfig`,
  :class:`agents.ValidityModelConfig`).

Per arm: the wall and process-CPU seconds of the ``train_bc`` call (samples, network, validity model; the
1-minute load average before and after), the epochs run, the validity fit's seconds, and on the feasible
assemblies of ``--val-split`` (never a test split): the network's mean loss per part node
(:func:`agents.train.evaluate_loss`), the top-1 plan of the network's own head (``head="network"``) and of the
default planner (the policy's head, ``"validity"``) replayed through ``AssemblySeq-v0``, with 95% Wilson
intervals, and how often the learned validity model's table disagrees with the simulator's
(:func:`validity_error`). Nothing privileged: the planners read neither the env's mask nor a validity table.

Writes ``benchmarks/results/bc_defaults_speed.{json,md}``. Run (about 15 min on one idle core)::

    .venv/bin/python -m benchmarks.bc_defaults_speed
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/bc_defaults_speed.py: run it from the repository root as "
                     "`python -m benchmarks.bc_defaults_speed`") from None

ARMS = ("before", "after")
"""The compared defaults."""


@dataclass
class Args:
    """What is compared.

    :param suite: the benchmark suite of the data (its cached splits, :func:`experts.load_suite`).
    :param train_split: the split trained on.
    :param val_split: the split measured on (feasible assemblies).
    :param train_data: an expert dataset directory to train on instead of the suite's split.
    :param val_data: an expert dataset directory to measure on instead of the suite's split.
    :param assemblies: feasible training assemblies (the first ones, as benchmarks/training_speed.py).
    :param max_val: cap on the measured assemblies (None: all feasible ones of the split).
    :param network_budget_s: optional time budget [s] of each plan of the network's head
        (``SearchConfig.time_budget_s``; None: none, as the default planner plans; a budget makes the figure
        depend on the machine's load).
    :param threads: torch intra-op threads of the whole run (``train_bc`` runs on its default, one thread,
        either way; more threads than free cores make the evaluation crawl on a busy machine).
    :param results_dir: where the result files go (default benchmarks/results).
    :param name: result files ``bc_defaults_speed_<name>.*``.
    :param quick: tiny budgets (smoke test): 12 assemblies, 5 measured, both arms cut to one epoch and 5
        validity steps.
    """

    suite: str = "flat-v0"
    train_split: str = "train"
    val_split: str = "val"
    train_data: str = ""
    val_data: str = ""
    assemblies: int = 1200
    max_val: int | None = None
    network_budget_s: float | None = None
    threads: int | None = 1
    results_dir: str = ""
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.assemblies, self.max_val = 12, 5


def _records(args: Args):
    import experts

    def load(path: str, split: str):
        return experts.load_dataset(path) if path else experts.load_suite(args.suite, split, progress=False)

    train = list(load(args.train_data, args.train_split).feasible_only())[: args.assemblies]
    val = [r for r in load(args.val_data, args.val_split) if r.feasible][: args.max_val]
    return train, val


def _configs(arm: str, quick: bool):
    """``(TrainConfig, ValidityModelConfig)`` of an arm (training silent)."""
    from agents import TrainConfig, ValidityModelConfig

    if arm == "before":
        tc, vc = TrainConfig.thesis(progress=False), ValidityModelConfig.long_fit()
    else:
        tc, vc = TrainConfig(progress=False), ValidityModelConfig()
    if quick:
        tc, vc = dataclasses.replace(tc, epochs=1), dataclasses.replace(vc, epochs=1, min_steps=5)
    return tc, vc


def _replay(pol, val, head: str, budget_s: float | None = None) -> dict:
    from agents import SearchConfig, evaluate_records
    from agents.intervals import wilson_interval

    t = time.perf_counter()
    rep = evaluate_records(pol, val, search=SearchConfig(head=head, max_sequences=1, time_budget_s=budget_s),
                           replay="env", step_metrics=False)
    n = sum(int(d["num_assemblies"]) for d in rep.by_size.values())
    k = round(rep.replay_success * n)
    return {"head": head, "time_budget_s": budget_s, "successes": k, "assemblies": n, "rate": k / n if n else None,
            "interval95": wilson_interval(k, n), "seconds": time.perf_counter() - t}


def validity_error(vm, records) -> float:
    """The fraction of (state, unplaced part) pairs, over every state of every record, where ``vm``'s table
    (thresholded at 0.5) disagrees with the record's stored (MuJoCo) validity table."""
    import numpy as np

    wrong = total = 0
    for r in records:
        states = np.arange(1 << r.num_parts)
        truth = r.solution.table.valid_action_masks(states)
        unplaced = ((states[:, None] >> np.arange(r.num_parts)) & 1) == 0
        wrong += int((vm.predict_table(r.assembly).valid_action_masks(states) != truth)[unplaced].sum())
        total += int(unplaced.sum())
    return wrong / max(total, 1)


def _arm(arm: str, train, val, val_samples, args: Args) -> dict:
    import agents
    from agents.train import evaluate_loss

    tc, vc = _configs(arm, args.quick)
    load0 = os.getloadavg()[0]
    w, c = time.perf_counter(), time.process_time()
    pol = agents.train_bc(train, train=tc, validity=vc)
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    info = pol.train_info
    vm = info["validity_model"]
    row = {"arm": arm, "train_config": tc.to_dict(), "validity_config": vc.to_dict(), "wall_s": wall, "cpu_s": cpu,
           "load_1min": [load0, os.getloadavg()[0]], "prepare_s": info["prepare_seconds"],
           "network_s": info["train_seconds"], "epochs_run": len(info["history"]), "best_epoch": info["best_epoch"],
           "stopped": info["stopped"], "num_train_samples": info["num_train_samples"],
           "validity_fit_s": vm["prepare_seconds"] + vm["train_seconds"],
           "validity_steps": len(vm["history"]) * -(-vm["num_pair_samples"] // vc.batch_size),
           "split_val_loss": info["best_val_loss"], "val_loss": evaluate_loss(pol.model, val_samples),
           "validity_error": validity_error(pol.validity, val)}
    row["network_head"] = _replay(pol, val, "network", args.network_budget_s)
    row["default_planner"] = _replay(pol, val, pol.head)
    print(f"{arm}: {wall:.1f} s wall, {cpu:.1f} s CPU, {row['epochs_run']} epochs, val loss {row['val_loss']:.4f}, "
          f"network top-1 {row['network_head']['rate']:.4f}, default top-1 {row['default_planner']['rate']:.4f}",
          flush=True)
    return row


def run(args: Args) -> dict:
    from agents.samples import build_samples

    C.setup(args.threads)
    train, val = _records(args)
    val_samples = build_samples(val)
    rows = [_arm(arm, train, val, val_samples, args) for arm in ARMS]
    return {"num_train": len(train), "num_val": len(val), "rows": rows, "cpus": len(os.sched_getaffinity(0))}


def _rate(r: dict) -> str:
    lo, hi = r["interval95"] or (float("nan"), float("nan"))
    return f"{r['successes']}/{r['assemblies']} = {r['rate']:.3f} [{lo:.3f}, {hi:.3f}]"


def report(args: Args, res: dict) -> tuple[str, None]:
    rows = [[r["arm"], f"{r['wall_s']:.1f}", f"{r['cpu_s']:.1f}",
             f"{r['load_1min'][0]:.1f}-{r['load_1min'][1]:.1f}", f"{r['epochs_run']} ({r['best_epoch']})",
             f"{r['network_s']:.1f}", f"{r['validity_fit_s']:.1f} ({r['validity_steps']:,})", f"{r['val_loss']:.4f}",
             _rate(r["network_head"]), f"{100 * r['validity_error']:.3f}%", _rate(r["default_planner"])]
            for r in res["rows"]]
    before = next(r for r in res["rows"] if r["arm"] == "before")
    after = next(r for r in res["rows"] if r["arm"] == "after")
    head = (f"`agents.train_bc(records)` on the first {res['num_train']:,} feasible assemblies of `{args.suite}` "
            f"`{args.train_split}`, measured on the {res['num_val']:,} feasible assemblies of `{args.val_split}`; both "
            f"arms in one process of this checkout, one after the other, on one torch thread, {res['cpus']} CPUs. "
            "before: `TrainConfig.thesis()` (33 epochs at a constant 0.002182), `ValidityModelConfig.long_fit()` "
            "(10 epochs, >= 4,000 steps at 0.002); after: today's defaults. "
            f"Seed 0 for both (the library default). Speed-up: {before['wall_s'] / after['wall_s']:.1f}x wall, "
            f"{before['cpu_s'] / after['cpu_s']:.1f}x CPU.")
    md = "\n".join(["## train_bc defaults, before and after the speed-up", "", head, "",
                    C.md_table(["defaults", "wall s", "CPU s", "load (1 min)", "epochs run (best)", "network s",
                                "validity fit s (steps)", "val loss", "network head top-1 on val [95%]",
                                "validity table error on val", "default planner top-1 on val [95%]"], rows,
                               "lrrrrrrrrrr"),
                    "", "Top-1: the planner's first sequence replayed through `AssemblySeq-v0`; val loss: the "
                        "network's thesis loss per part node over every expert state of the measured assemblies; "
                        "validity table error: the (state, unplaced part) pairs, over every state, where the learned "
                        "validity model's table disagrees with the simulator's; the network head plans with a "
                        f"time budget of {args.network_budget_s} s per assembly (None: none). Seconds: `time.perf_counter` and "
                        "`time.process_time` around the `train_bc` call.",
                    ""])
    return md, None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.bc_defaults_speed", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
