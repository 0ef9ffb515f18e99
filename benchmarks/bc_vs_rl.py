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
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from benchmarks import _common as C

RL_ARMS = ("maskable_ppo_graph", "maskable_ppo_graph_bc", "ppo_graph", "dqn_graph", "maskable_ppo_mlp", "ppo_mlp",
           "dqn_mlp")
NATURAL_ARMS = ("natural_nofilter", "natural_filter")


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


# ------------------------------------------------------------------------------------------ data
def _data(args: Args):
    """``(train records, held-out records, dataset robot)``: the feasible 3-7 part assemblies, split."""
    import experts

    data = experts.load_dataset(args.dataset)
    robot = data.robot
    feas = data.feasible_only().filter(lambda r: 3 <= r.num_parts <= 7)
    frac = min(0.5, args.test_assemblies / len(feas))
    train, test = feas.split((1.0 - frac, frac), seed=args.seed)
    return train, test, robot, data


def _subset(records, n: int, seed: int):
    if n >= len(records):
        return records
    frac = n / len(records)
    return records.split((frac, 1.0 - frac), seed=seed)[0]


def _stats(s) -> dict:
    return {"episodes": s.episodes, "success_rate": s.success_rate, "dead_end_rate": s.dead_end_rate,
            "invalid_rate": s.invalid_rate, "by_size": s.by_size, "seconds": s.seconds}


def _env(items, robot, **kw):
    import gymnasium as gym

    import asp_gym  # noqa: F401

    return gym.make("AssemblySeq-v0", assemblies=items, robot=robot, **kw)


def _search_eval(policy, items, robot, args: Args, budget_ms: float | None = None, **env_kw) -> dict:
    from agents import SearchAgent, TableMask, evaluate
    from agents.search_agent import DEFAULT_AGENT_SEARCH

    budget_ms = args.search_budget_ms if budget_ms is None else budget_ms
    env = _env(items, robot, **env_kw)
    agent = SearchAgent(policy, TableMask.from_env(env),
                        search=replace(DEFAULT_AGENT_SEARCH, time_budget_s=budget_ms / 1e3))
    out = _stats(evaluate(agent, env, assemblies=list(items)))
    out["plan_ms_mean"] = 1000.0 * agent.plan_seconds / max(agent.planned_episodes, 1)
    out["budget_ms"] = budget_ms
    return out


def _searches(policy, items, robot, args: Args, **env_kw) -> dict:
    """``{"search": at the equal budget, "search_long": at the generous one}``."""
    out = {"search": _search_eval(policy, items, robot, args, **env_kw)}
    if args.search_budget_long_ms:
        out["search_long"] = _search_eval(policy, items, robot, args, args.search_budget_long_ms, **env_kw)
    return out


# ------------------------------------------------------------------------------------------ jobs
def job_expert(args, train, test, robot) -> dict:
    from agents import evaluate
    from experts import ExpertPolicy

    env = _env(test, robot)
    return {"greedy": _stats(evaluate(ExpertPolicy(env, mode="uniform", seed=args.seed), env, assemblies=list(test)))}


def job_masked_random(args, train, test, robot) -> dict:
    from agents import MaskedRandomPolicy, evaluate

    env = _env(test, robot)
    return {"greedy": _stats(evaluate(MaskedRandomPolicy(seed=args.seed), env, assemblies=list(test)))}


def _bc_path(args, n: int) -> Path:
    return Path(args.out) / "models" / f"bc_{n}.pt"


def _train_bc(args, train, n: int):
    import agents
    from agents.rl import rl_network_config

    recs = _subset(train, n, args.seed)
    t0 = time.perf_counter()
    pol = agents.train_bc(recs, network=rl_network_config("compact"), validity=False,
                          train=agents.TrainConfig(epochs=args.bc_epochs, seed=args.seed, num_threads=args.threads,
                                                   progress=args.progress, patience=3))
    pol.train_info["wall_seconds"] = time.perf_counter() - t0
    pol.save(_bc_path(args, n))
    return pol, len(recs)


def job_bc(args, train, test, robot, n: int) -> dict:
    from agents import BCPolicy, evaluate

    pol, used = _train_bc(args, train, n)
    env = _env(test, robot)
    greedy = _stats(evaluate(BCPolicy(pol.model, mode="greedy", use_action_mask=True, robot=pol.robot), env,
                             assemblies=list(test)))
    unmasked = _stats(evaluate(BCPolicy(pol.model, mode="greedy", robot=pol.robot), env, assemblies=list(test)))
    return {"demos": used, "train_seconds": pol.train_info["wall_seconds"],
            "train_states": pol.train_info["num_train_samples"], "greedy": greedy, "greedy_unmasked": unmasked,
            **_searches(pol, test, robot, args)}


def _rl_spec(name: str) -> tuple[str, str, bool]:
    """``(algo, extractor, from BC)`` of an RL job name."""
    bc = name.endswith("_bc")
    base = name[:-3] if bc else name
    algo, extractor = base.rsplit("_", 1)
    return algo, extractor, bc


def job_rl(args, train, test, robot, name: str) -> dict:
    from agents import BCPolicy, RLConfig, train_rl
    from agents.rl import evaluate_rl

    algo, extractor, from_bc = _rl_spec(name)
    steps = args.graph_steps if extractor == "graph" else args.mlp_steps
    init = None
    if from_bc:
        n = max(args.demos)
        path = _bc_path(args, n)
        init = BCPolicy.load(path) if path.exists() else _train_bc(args, train, n)[0]
    cfg = RLConfig(total_timesteps=steps, n_envs=args.n_envs, seed=args.seed, extractor=extractor,
                   eval_every=max(steps // args.curve_points, 1), eval_episodes=args.curve_episodes,
                   progress=args.progress, num_threads=args.threads)
    pol = train_rl(algo, train, eval_assemblies=test, init_from=init, config=cfg)
    pol.save(Path(args.out) / "models" / f"{name}.pt")
    info = pol.train_info
    kw = dict(pol.env_options, robot=pol.robot)
    final = _stats(evaluate_rl(pol, list(test), env_kwargs=kw))
    env_kw = {k: v for k, v in pol.env_options.items() if k in ("workspace_features", "geometry_features")}
    return {"algo": algo, "extractor": extractor, "from_bc": from_bc, "timesteps": info["timesteps"],
            "train_seconds": info["train_seconds"], "steps_per_s": info["steps_per_s"], "curve": info["curve"],
            "greedy": final, **_searches(pol, test, robot, args, **env_kw)}


def _natural(args, robot):
    """``(train pool, held-out pool)`` of the natural mix, tables built up front in worker processes."""
    from asp_gym.episodes import build_pool

    pool = build_pool(args.natural_pool + args.natural_test, robot=robot, seed=args.seed + 1,
                      workers=1 if args.quick else 2)
    return pool[: args.natural_pool], pool[args.natural_pool:]


def _feasible(item) -> bool:
    import experts

    return experts.solve_table(item.table).feasible


def _natural_scorer(args, train):
    """The default feasibility scorer fitted on feasible dataset records (cached in ``--out``)."""
    from agents import FeasibilityScorer, fit_feasibility

    path = Path(args.out) / "models" / "feasibility.pt"
    if path.exists():
        return FeasibilityScorer.load(path), None
    t0 = time.perf_counter()
    tiny = {"validity_model": {"hidden": 16, "layers": 1, "epochs": 1, "min_steps": 20}} if args.quick else {}
    scorer = fit_feasibility(_subset(train, args.feasibility_records, args.seed), seed=args.seed, **tiny)
    fit_s = time.perf_counter() - t0
    scorer.save(path)
    return scorer, fit_s


def job_natural(args, train, test, robot, with_filter: bool) -> dict:
    from agents import RLConfig, train_rl
    from agents.rl import evaluate_rl

    pool, held = _natural(args, robot)
    scorer, fit_s = _natural_scorer(args, train)
    feas = np.array([_feasible(x) for x in held])
    keep = np.array([scorer(x.assembly) >= scorer.threshold for x in held])
    filt = {"method": scorer.config.method, "threshold": scorer.threshold, "fit_seconds": fit_s,
            "held_out_feasible_kept": float(keep[feas].mean()) if feas.any() else None,
            "held_out_infeasible_rejected": float((~keep[~feas]).mean()) if (~feas).any() else None}
    cfg = RLConfig(total_timesteps=args.natural_steps, n_envs=args.n_envs, seed=args.seed, extractor="mlp",
                   eval_every=max(args.natural_steps // args.curve_points, 1), eval_episodes=None,
                   progress=args.progress, num_threads=args.threads)
    pol = train_rl("maskable_ppo", pool, eval_assemblies=held, feasibility_filter=scorer if with_filter else None,
                   config=cfg, env_kwargs={"robot": robot})
    info = pol.train_info
    kw = dict(pol.env_options, robot=robot)
    kept = [x for x, k in zip(held, keep, strict=True) if k]
    return {"filter": filt if with_filter else {}, "scorer_on_held_out": filt, "timesteps": info["timesteps"],
            "train_seconds": info["train_seconds"], "train_episodes": info["train_episodes"],
            "train_successes": info["train_successes"], "curve": info["curve"], "held_out": len(held),
            "held_out_feasible_fraction": float(feas.mean()),
            "train_feasible_fraction": float(np.mean([_feasible(x) for x in pool])),
            "greedy_feasible_only": _stats(evaluate_rl(pol, [x for x, f in zip(held, feas, strict=True) if f],
                                                       env_kwargs=kw)),
            "greedy_filter_accepted": _stats(evaluate_rl(pol, kept, env_kwargs=kw)) if kept else None}


def run(args: Args) -> dict:
    train, test, robot, data = _data(args)
    key = {"dataset": args.dataset, "records": len(data), "seed": args.seed, "test": args.test_assemblies}
    res: dict = {"dataset": args.dataset, "train_assemblies": len(train), "test_assemblies": len(test),
                 "test_by_size": {n: len(d) for n, d in test.by_size().items()}, "robot": robot.name, "jobs": {}}
    jobs = [("expert", {}, lambda: job_expert(args, train, test, robot)),
            ("masked_random", {}, lambda: job_masked_random(args, train, test, robot))]
    searches = {"search_ms": [args.search_budget_ms, args.search_budget_long_ms]}
    for n in args.demos:
        jobs.append((f"bc_{n}", {"epochs": args.bc_epochs, **searches}, lambda n=n: job_bc(args, train, test, robot, n)))
    for name in RL_ARMS:
        _, extractor, from_bc = _rl_spec(name)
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


# ------------------------------------------------------------------------------------------ report
LABELS = {
    "expert": "expert (ceiling)", "masked_random": "masked-random",
    "maskable_ppo_graph": "MaskablePPO + graph", "maskable_ppo_graph_bc": "MaskablePPO + graph, from BC",
    "ppo_graph": "PPO + graph", "dqn_graph": "DQN + graph", "maskable_ppo_mlp": "MaskablePPO + MLP",
    "ppo_mlp": "PPO + MLP", "dqn_mlp": "DQN + MLP",
}


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def steps_to_reach(curve: list[dict], target: float) -> int | None:
    """The first env-step count at which the held-out success reached ``target`` (None: never)."""
    for p in curve:
        if p["success_rate"] >= target:
            return int(p["timesteps"])
    return None


def _bc_reference(jobs: dict) -> tuple[str, dict] | None:
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    return (bcs[-1][1], jobs[bcs[-1][1]]) if bcs else None


def report(args: Args, res: dict) -> str:
    jobs = res["jobs"]
    sizes = sorted(int(n) for n in res["test_by_size"])
    ref = _bc_reference(jobs)
    md = [f"Held-out set: {res['test_assemblies']} feasible assemblies of 3-7 parts of `{res['dataset']}` (per size: "
          + ", ".join(f"{n}: {c}" for n, c in sorted(res["test_by_size"].items(), key=lambda t: int(t[0])))
          + f"), robot {res['robot']}; RL and BC train on the other {res['train_assemblies']:,} feasible assemblies "
          f"(RL: episodes drawn from them with their stored tables). Every evaluation is one episode per held-out "
          f"assembly in `AssemblySeq-v0`. *Greedy*: the most probable action (MaskablePPO and masked BC among the "
          f"valid ones); *with search*: `agents.SearchAgent`, the policy's probabilities ordering a depth-first "
          f"search pruned by the env's validity table, {args.search_budget_ms:g} ms per episode for every agent. "
          "Training times, steps/s and the equal-time search ran single-threaded on a shared 2-core machine "
          "(other jobs beside them): wall-clock figures are upper bounds.",
          *(["", f"The jobs were computed beforehand by processes running this script with `--only <jobs>` and the "
                 f"same other options (see the script's docstring), and read back from `{args.out}/jobs/`."]
            if args.report_only else []),
          "", "### Success on held-out feasible assemblies", "", _success_table(args, jobs, ref), "",
          "BC rows: the same compact graph network as the RL graph extractor (`agents.rl.rl_network_config()`), "
          f"behaviour-cloned for at most {args.bc_epochs} epochs; *env steps to reach*: MaskablePPO rows against "
          "masked BC greedy, PPO and DQN (no mask) against BC greedy without the mask, the largest BC; "
          "learning-curve resolution: "
          f"{args.curve_points} points of {args.curve_episodes} held-out assemblies.", "",
          "### Greedy success per assembly size", "",
          C.md_table(["agent", *[f"A{n}" for n in sizes]],
                     [[_label(k, jobs[k]), *[_pct(_by_size(jobs[k], n).get("success_rate")) for n in sizes]]
                      for k in _order(jobs)])]
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    if bcs:
        md += ["", "### BC against the number of demonstrations", "", C.md_table(
            ["demonstrations (assemblies)", "training states", "training time", "greedy (masked)", "greedy (no mask)",
             f"with search, {args.search_budget_ms:g} ms", f"with search, {args.search_budget_long_ms:g} ms"],
            [[f"{d:,}", f"{jobs[k]['train_states']:,}", f"{jobs[k]['train_seconds']:.0f} s",
              _pct(jobs[k]["greedy"]["success_rate"]), _pct(jobs[k]["greedy_unmasked"]["success_rate"]),
              _pct(jobs[k]["search"]["success_rate"]), _pct(jobs[k].get("search_long", {}).get("success_rate"))]
             for d, k in bcs])]
    if any(k in jobs for k in NATURAL_ARMS):
        md += _natural_section(args, jobs)
    return "\n".join(md) + "\n"


def _order(jobs: dict) -> list[str]:
    """The jobs present, in the tables' row order."""
    order = ["expert", "masked_random", *[k for k in jobs if k.startswith("bc_")], *RL_ARMS]
    return [k for k in order if k in jobs]


def _label(k: str, v: dict) -> str:
    return LABELS.get(k, f"BC, {v.get('demos')} demos" if k.startswith("bc_") else k)


def _by_size(v: dict, n: int) -> dict:
    bs = v["greedy"]["by_size"]
    return bs.get(str(n), bs.get(n, {}))


def _success_table(args: Args, jobs: dict, ref: tuple[str, dict] | None) -> str:
    """The table of greedy and with-search success of every agent (BC also without the mask)."""
    ref_masked = ref[1]["greedy"]["success_rate"] if ref else None
    ref_unmasked = ref[1]["greedy_unmasked"]["success_rate"] if ref else None
    rows = []
    for k in _order(jobs):
        v = jobs[k]
        g = v["greedy"]
        reach = "-"
        if "curve" in v and ref:
            target = ref_masked if v.get("algo") == "maskable_ppo" else ref_unmasked
            s = steps_to_reach(v["curve"], target)
            best = max(p["success_rate"] for p in v["curve"])
            reach = (f"{s:,} (BC {_pct(target)})" if s is not None
                     else f"not reached (BC {_pct(target)}; best {_pct(best)})")
        rows.append([_label(k, v), f"{v['timesteps']:,}" if "timesteps" in v else "-",
                     f"{v.get('train_seconds', 0):.0f} s" if "train_seconds" in v else "-",
                     _pct(g["success_rate"]), _pct(g["dead_end_rate"]), _pct(g["invalid_rate"]),
                     _pct(v["search"]["success_rate"]) if "search" in v else "-",
                     _pct(v["search_long"]["success_rate"]) if "search_long" in v else "-", reach,
                     f"{v['steps_per_s']:.0f}" if "steps_per_s" in v else "-"])
        if k.startswith("bc_"):
            gu = v["greedy_unmasked"]
            rows.append([f"{_label(k, v)}, greedy without the mask", "-", "-", _pct(gu["success_rate"]),
                         _pct(gu["dead_end_rate"]), _pct(gu["invalid_rate"]), "-", "-", "-", "-"])
    return C.md_table(["agent", "env steps", "training time", "greedy success", "dead end", "invalid",
                       f"with search, {args.search_budget_ms:g} ms", f"with search, {args.search_budget_long_ms:g} ms",
                       "env steps to reach BC greedy success", "steps/s"], rows)


def _natural_section(args: Args, jobs: dict) -> list[str]:
    """The natural-mix section: training with and without the FeasibilityFilter."""
    md = ["", "### Natural mix, with and without the FeasibilityFilter (MaskablePPO + MLP)", ""]
    any_nat = jobs.get("natural_filter") or jobs.get("natural_nofilter")
    nf = any_nat.get("scorer_on_held_out") or any_nat.get("filter") or {}
    fit = f" in {nf['fit_seconds']:.0f} s" if nf.get("fit_seconds") else ""
    md.append(f"Generated natural mix ({args.natural_pool:,} training and {any_nat['held_out']} held-out "
              f"assemblies; feasible: {_pct(any_nat['train_feasible_fraction'])} of training, "
              f"{_pct(any_nat['held_out_feasible_fraction'])} of held-out, which bounds the held-out success). "
              + (f"Filter: `asp_gym.wrappers.FeasibilityFilter` with the default scorer of `agents.fit_feasibility` "
                 f"(`{nf.get('method')}`, threshold {nf.get('threshold'):.3g}), fitted on "
                 f"{args.feasibility_records:,} feasible dataset records{fit}; on the held-out pool it keeps "
                 f"{_pct(nf.get('held_out_feasible_kept'))} of the feasible and rejects "
                 f"{_pct(nf.get('held_out_infeasible_rejected'))} of the infeasible assemblies." if nf else ""))
    arms = [n for n in NATURAL_ARMS if n in jobs]
    rows = []
    for n in arms:
        v = jobs[n]
        per_k = 1000.0 * v.get("train_successes", 0) / max(v["timesteps"], 1)
        acc = v.get("greedy_filter_accepted") or {}
        rows.append(["filtered" if n == "natural_filter" else "all", f"{v['timesteps']:,}",
                     f"{v.get('train_episodes', 0):,}", f"{per_k:.1f}", _pct(v["curve"][-1]["success_rate"]),
                     _pct(v["greedy_feasible_only"]["success_rate"]), _pct(acc.get("success_rate"))])
    curves = {n: {p["timesteps"]: p["success_rate"] for p in jobs[n]["curve"]} for n in arms}
    md += ["", C.md_table(["trained on", "env steps", "training episodes",
                           "successful training episodes per 1,000 env steps", "held-out success (all)",
                           "held-out success (feasible ones)", "held-out success (the ones the filter accepts)"], rows),
           "", "Held-out success (all natural-mix assemblies, infeasible ones count as failures) along training:", "",
           C.md_table(["env steps", *[n.replace("natural_", "") for n in arms]],
                      [[f"{t:,}", *[_pct(c.get(t)) for c in curves.values()]]
                       for t in sorted({t for c in curves.values() for t in c})]),
           "", "`nofilter` trains on every generated assembly; `filter` on those the FeasibilityFilter lets through "
           "(rejected draws are resampled), so fewer of its env steps go to assemblies no order completes."]
    return md


def figures(res: dict) -> dict:
    plt = C.plt()
    jobs = res["jobs"]
    out = {}
    arms = [k for k in RL_ARMS if k in jobs]
    if arms:
        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        for k in arms:
            c = jobs[k]["curve"]
            t = [p["timesteps"] for p in c]
            ax[0].plot(t, [p["success_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
            ax[1].plot([p["train_seconds"] for p in c], [p["success_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
            ax[2].plot(t, [p["dead_end_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
        ref = _bc_reference(jobs)
        for a in ax[:2]:
            if ref:
                a.axhline(ref[1]["greedy"]["success_rate"], color="k", ls="--", lw=0.8, label=f"BC greedy ({ref[1]['demos']} demos)")
            if "masked_random" in jobs:
                a.axhline(jobs["masked_random"]["greedy"]["success_rate"], color="grey", ls=":", lw=0.8, label="masked-random")
        ax[0].set(xlabel="env steps", ylabel="held-out greedy success", ylim=(0, 1.02), xlim=(0, None))
        ax[1].set(xlabel="training wall-clock [s]", ylabel="held-out greedy success", ylim=(0, 1.02))
        ax[2].set(xlabel="env steps", ylabel="held-out dead-end rate", ylim=(0, 1.02), xlim=(0, None))
        for a in (ax[0], ax[2]):
            a.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        out["curves.png"] = fig
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    if len(bcs) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        d = [x for x, _ in bcs]
        for key, label in (("greedy", "greedy (masked)"), ("greedy_unmasked", "greedy (no mask)"), ("search", "with search")):
            ax.plot(d, [jobs[k][key]["success_rate"] for _, k in bcs], marker="o", label=label)
        ax.set(xscale="log", xlabel="demonstrations (assemblies)", ylabel="held-out success", ylim=(0, 1.02),
               title="BC against the number of demonstrations")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out["bc_demos.png"] = fig
    nat = [k for k in NATURAL_ARMS if k in jobs]
    if nat:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        for k in nat:
            c = jobs[k]["curve"]
            ax.plot([p["timesteps"] for p in c], [p["success_rate"] for p in c], marker="o", label=k.replace("natural_", ""))
        ax.axhline(jobs[nat[0]]["held_out_feasible_fraction"], color="grey", ls=":", label="feasible fraction (ceiling)")
        ax.set(xlabel="env steps", ylabel="held-out success, natural mix", ylim=(0, 1.02),
               title="MaskablePPO + MLP, FeasibilityFilter")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out["natural.png"] = fig
    return out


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
