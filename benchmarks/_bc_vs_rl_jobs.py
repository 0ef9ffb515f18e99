"""The jobs of :mod:`benchmarks.bc_vs_rl`: the held-out split, the evaluation of an agent greedily and with
search, and one function per job (the expert, masked-random, BC with n demonstrations, an RL baseline, the
natural-mix runs with and without the FeasibilityFilter), each returning the job's JSON-able result."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from benchmarks._bc_vs_rl_args import Args

__all__ = ["NATURAL_ARMS", "RL_ARMS", "job_bc", "job_expert", "job_masked_random", "job_natural",
           "job_rl", "load_split", "rl_spec"]

RL_ARMS = ("maskable_ppo_graph", "maskable_ppo_graph_bc", "ppo_graph", "dqn_graph", "maskable_ppo_mlp", "ppo_mlp",
           "dqn_mlp")
"""The RL baselines' job names: ``<algo>_<extractor>``, with ``_bc`` when starting from BC weights
(:func:`rl_spec`)."""
NATURAL_ARMS = ("natural_nofilter", "natural_filter")
"""The natural-mix jobs: MaskablePPO + MLP without and with the FeasibilityFilter."""


# ------------------------------------------------------------------------------------------ data
def load_split(args: Args):
    """``(train records, held-out records, dataset robot, dataset)``: the feasible 3-7 part assemblies, split."""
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
    """The exact expert acting on the held-out assemblies (the ceiling)."""
    from agents import evaluate
    from experts import ExpertPolicy

    env = _env(test, robot)
    return {"greedy": _stats(evaluate(ExpertPolicy(env, mode="uniform", seed=args.seed), env, assemblies=list(test)))}


def job_masked_random(args, train, test, robot) -> dict:
    """Uniform among the valid actions, on the held-out assemblies."""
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
                          train=agents.TrainConfig.thesis(epochs=args.bc_epochs, seed=args.seed, num_threads=args.threads,
                                                   progress=args.progress, patience=3))
    pol.train_info["wall_seconds"] = time.perf_counter() - t0
    pol.save(_bc_path(args, n))
    return pol, len(recs)


def job_bc(args, train, test, robot, n: int) -> dict:
    """BC on ``n`` demonstrations (saved to ``--out``): greedy with and without the mask, with search."""
    from agents import BCPolicy, evaluate

    pol, used = _train_bc(args, train, n)
    env = _env(test, robot)
    greedy = _stats(evaluate(BCPolicy(pol.model, mode="greedy", use_action_mask=True, robot=pol.robot), env,
                             assemblies=list(test)))
    unmasked = _stats(evaluate(BCPolicy(pol.model, mode="greedy", robot=pol.robot), env, assemblies=list(test)))
    return {"demos": used, "train_seconds": pol.train_info["wall_seconds"],
            "train_states": pol.train_info["num_train_samples"], "greedy": greedy, "greedy_unmasked": unmasked,
            **_searches(pol, test, robot, args)}


def rl_spec(name: str) -> tuple[str, str, bool]:
    """``(algo, extractor, from BC)`` of an RL job name."""
    bc = name.endswith("_bc")
    base = name[:-3] if bc else name
    algo, extractor = base.rsplit("_", 1)
    return algo, extractor, bc


def job_rl(args, train, test, robot, name: str) -> dict:
    """The RL baseline ``name`` (:data:`RL_ARMS`, saved to ``--out``): its learning curve, greedy and with
    search."""
    from agents import BCPolicy, RLConfig, train_rl
    from agents.rl import evaluate_rl

    algo, extractor, from_bc = rl_spec(name)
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
    """MaskablePPO + MLP on the natural mix, with or without the FeasibilityFilter; the scorer's accuracy on the
    held-out pool and the held-out success on all, the feasible and the accepted assemblies."""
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

