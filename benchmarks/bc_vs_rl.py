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

This module holds the arguments and the list of jobs; the jobs themselves are in
``benchmarks/_bc_vs_rl_jobs.py``, the Markdown and the figures in ``benchmarks/_bc_vs_rl_report.py``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/bc_vs_rl.py: run it from the repository root as "
                     "`python -m benchmarks.bc_vs_rl`") from None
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


@dataclass
class Args:
    dataset: str = field(default="runs/data/default20k", metadata={"help": "expert dataset (asp-gym generate)"})
    out: str = field(default="runs/bc_vs_rl", metadata={"help": "models and per-job results"})
    test_assemblies: int = field(default=500, metadata={"help": "held-out feasible assemblies (3-7 parts)"})
    demos: tuple[int, ...] = field(default=(100, 400, 1600), metadata={
        "help": "numbers of demonstrations (expert-labelled training assemblies) for BC; the largest one "
                "initialises maskable_ppo_graph_bc"})
    bc_epochs: int = field(default=10, metadata={"help": "BC epochs"})
    graph_steps: int = field(default=20_000, metadata={"help": "env steps of each graph-extractor RL baseline"})
    mlp_steps: int = field(default=50_000, metadata={"help": "env steps of each MLP RL baseline"})
    curve_points: int = field(default=6, metadata={"help": "held-out evaluations along each learning curve"})
    curve_episodes: int = field(default=200, metadata={"help": "held-out assemblies per learning-curve point"})
    n_envs: int = field(default=16, metadata={"help": "parallel envs of each RL baseline (DummyVecEnv)"})
    search_budget_ms: float = field(default=50.0, metadata={"help": "planning time per episode of every agent "
                                                                     "acting with search [ms]"})
    search_budget_long_ms: float = field(default=1000.0, metadata={
        "help": "a second, generous planning time per episode [ms] (0: not measured)"})
    natural_pool: int = field(default=1500, metadata={"help": "natural-mix training assemblies (generated)"})
    natural_test: int = field(default=300, metadata={"help": "natural-mix held-out assemblies (generated)"})
    natural_steps: int = field(default=40_000, metadata={"help": "env steps of each natural-mix RL run"})
    feasibility_records: int = field(default=2000, metadata={"help": "feasible training records the "
                                                                      "feasibility scorer is fitted on"})
    seed: int = field(default=0, metadata={"help": "seed of the split, the subsets and every model"})
    threads: int = field(default=1, metadata={"help": "torch threads"})
    only: str = field(default="", metadata={"help": "comma list of jobs to compute in this process (see the module "
                                                   "docstring; empty: all)"})
    report_only: bool = field(default=False, metadata={"help": "only write the report from the stored jobs"})
    progress: bool = field(default=False, metadata={"help": "progress bars"})
    long: bool = field(default=False, metadata={"help": "1M env steps for every RL baseline"})
    quick: bool = field(default=False, metadata={"help": "tiny budgets (smoke test)"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "result files bc_vs_rl_<name>.* (another configuration "
                                                   "committed next to the default one)"})

    def __post_init__(self) -> None:
        if self.long:
            self.graph_steps = self.mlp_steps = 1_000_000
            self.natural_steps = 200_000
            self.curve_points = 12
        if self.quick:
            self.test_assemblies, self.demos, self.bc_epochs = 12, (8, 16), 1
            self.graph_steps = self.mlp_steps = self.natural_steps = 128
            self.curve_points, self.curve_episodes, self.n_envs = 2, 8, 4
            self.natural_pool, self.natural_test, self.feasibility_records = 12, 8, 24
            self.search_budget_ms, self.search_budget_long_ms = 20.0, 100.0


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
