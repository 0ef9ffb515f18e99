"""Imitation versus RL on one env: BC and the RL baselines on the same held-out assemblies (issue 12).

One held-out set of feasible 3-7 part assemblies of ``--dataset`` (a seeded split; RL and BC train on the
other part, RL episodes drawn from it with its stored validity tables), results overall and per size:

* the RL baselines of :func:`agents.train_rl`: PPO, DQN and MaskablePPO with the MLP encoder and with the
  graph extractor (the Graph Assembly Network trunk with per-part heads), MaskablePPO + graph also
  starting from BC weights; learning curves (greedy success and dead-end rate on held-out assemblies)
  against env steps and against training wall-clock; the final policy acting greedily and acting with
  search (:class:`agents.SearchAgent`: its probabilities order a depth-first search pruned by the env's
  validity table, ``--search-budget-ms`` per episode for every agent);
* masked-random (uniform among the valid actions) and the exact expert (the ceiling: 100% on feasible
  assemblies by definition);
* BC (the same graph network, behaviour-cloned) greedy -- with and without the action mask -- and with
  search, as a function of the number of demonstrations (expert-labelled training assemblies);
* on the natural mix of the default generator (feasible and infeasible assemblies, tables built up front
  in worker processes), MaskablePPO with and without ``asp_gym.wrappers.FeasibilityFilter`` (the default
  scorer of :func:`agents.fit_feasibility`, fitted on feasible dataset records): held-out success per env
  step.

Every evaluation episode runs in ``AssemblySeq-v0``. Writes ``benchmarks/results/bc_vs_rl.{json,md}`` and
``bc_vs_rl_*.png``; models and per-job results go to ``--out`` (reused by reruns with the same settings).
The default budgets are meant for the shared 2-core machine, two processes (one per core) then a report::

    .venv/bin/python -m benchmarks.bc_vs_rl --only expert,masked_random,bc_100,bc_400,bc_1600,maskable_ppo_graph_bc,ppo_graph,natural_nofilter,natural_filter &
    .venv/bin/python -m benchmarks.bc_vs_rl --only maskable_ppo_graph,dqn_graph,maskable_ppo_mlp,ppo_mlp,dqn_mlp
    .venv/bin/python -m benchmarks.bc_vs_rl --report-only

``--long`` trains every RL baseline for 1M env steps (hours on this machine). The committed longer run of
MaskablePPO + graph extractor (``bc_vs_rl_long``; ``bc_1600``, ``expert`` and ``masked_random`` copied from
the default run's jobs) is::

    .venv/bin/python -m benchmarks.bc_vs_rl --only maskable_ppo_graph --graph-steps 500000 --curve-points 20 --name long --out runs/bc_vs_rl_long
    .venv/bin/python -m benchmarks.bc_vs_rl --report-only --graph-steps 500000 --curve-points 20 --name long --out runs/bc_vs_rl_long

This module holds the list of jobs; the arguments are in ``benchmarks/_bc_vs_rl_args.py`` (:class:`Args`, imported
here), the jobs themselves in ``benchmarks/_bc_vs_rl_jobs.py``, the Markdown and the figures in
``benchmarks/_bc_vs_rl_report.py``.
"""

from __future__ import annotations

import sys
import time

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/bc_vs_rl.py: run it from the repository root as "
                     "`python -m benchmarks.bc_vs_rl`") from None
from benchmarks._bc_vs_rl_args import Args
from benchmarks._bc_vs_rl_jobs import (
    NATURAL_ARMS,
    RL_ARMS,
    job_bc,
    job_expert,
    job_masked_random,
    job_natural,
    job_rl,
    load_split,
    rl_spec,
)
from benchmarks._bc_vs_rl_report import figures, report


def run(args: Args) -> dict:
    """Every job's result (computed, or reused from ``--out``), with the split's sizes."""
    train, test, robot, data = load_split(args)
    key = {"dataset": args.dataset, "records": len(data), "seed": args.seed, "test": args.test_assemblies}
    res: dict = {"dataset": args.dataset, "train_assemblies": len(train), "test_assemblies": len(test),
                 "test_by_size": {n: len(d) for n, d in test.by_size().items()}, "robot": robot.name, "jobs": {}}
    jobs = [("expert", {}, lambda: job_expert(args, train, test, robot)),
            ("masked_random", {}, lambda: job_masked_random(args, train, test, robot))]
    searches = {"search_ms": [args.search_budget_ms, args.search_budget_long_ms]}
    for n in args.demos:
        jobs.append((f"bc_{n}", {"epochs": args.bc_epochs, **searches}, lambda n=n: job_bc(args, train, test, robot, n)))
    for name in RL_ARMS:
        _, extractor, from_bc = rl_spec(name)
        steps = args.graph_steps if extractor == "graph" else args.mlp_steps
        jk = {"steps": steps, "n_envs": args.n_envs, "curve": [args.curve_points, args.curve_episodes],
              **searches, **({"bc": [max(args.demos), args.bc_epochs]} if from_bc else {})}
        jobs.append((name, jk, lambda name=name: job_rl(args, train, test, robot, name)))
    for name in NATURAL_ARMS:
        jk = {"steps": args.natural_steps, "pool": [args.natural_pool, args.natural_test],
              "feasibility_records": args.feasibility_records, "curve": args.curve_points}
        jobs.append((name, jk, lambda name=name: job_natural(args, train, test, robot, name == "natural_filter")))
    for name, jk, fn in jobs:
        out = C.cached_job(args, name, {**key, **jk}, fn)
        if out is not None:
            res["jobs"][name] = out
    return res


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    C.setup(args.threads)
    t0 = time.perf_counter()
    res = run(args)
    res["seconds"] = time.perf_counter() - t0
    md = report(args, C.as_plain(res))
    name = C.result_name("bc_vs_rl", args.name or ("quick" if args.quick else ""))
    C.write_outputs(name, args, C.as_plain(res), md, figures(C.as_plain(res)), C.command_line("benchmarks.bc_vs_rl", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
