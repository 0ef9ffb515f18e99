"""Scoring one policy on one split's records: one episode per assembly in each mode, a :class:`Row` each.

The episodes run in ``AssemblySeq-v0`` on the records' robot, reset with ``options={"assembly": record}``
(the record carries its validity table, so no MuJoCo check runs at reset), and are counted by
:func:`agents.evaluate`. Rates get Wilson intervals over the assemblies; :func:`over_seeds` merges the
rows of several training seeds into means with t intervals.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from agents.benchmark_agents import (
    PhasePolicy,
    control_agent,
    has_probabilities,
    model_only_agent,
    oracle_agent,
)
from agents.benchmark_config import BenchmarkConfig
from agents.benchmark_result import Row
from agents.evaluation import EpisodeStats, evaluate
from agents.intervals import t_interval, wilson_interval

__all__ = ["make_env", "score_policy", "score_control", "over_seeds", "MODE_TITLES"]

MODE_TITLES = {"greedy": "greedy", "model-only": "model-only search", "oracle": "oracle search"}
"""The mode names of the rows."""

_RATES = ("success", "dead_end", "invalid")


def make_env(records: Sequence):
    """An ``AssemblySeq-v0`` env on the records' robot, big enough for their largest assembly."""
    import gymnasium as gym

    import asp_gym  # noqa: F401

    size = max([7, *(int(r.assembly.num_parts) for r in records)])
    return gym.make("AssemblySeq-v0", max_parts=size, robot=getattr(records, "robot", None))


def _run(phase: PhasePolicy, env, records: Sequence, config: BenchmarkConfig) -> EpisodeStats:
    return evaluate(phase, env, assemblies=list(records), seed=config.episode_seed, progress=config.progress)


def _row(split: str, agent: str, mode: str, given: str, stats: EpisodeStats, phase: PhasePolicy) -> Row:
    """The row of one mode's episodes: counts -> rates with Wilson intervals, plan statistics."""
    n = stats.episodes
    dead = stats.failures.get("dead_end", 0)
    failed = sum(stats.failures.values())
    counts = {"success": n - failed, "dead_end": dead, "invalid": failed - dead}
    figures = {}
    for key, k in counts.items():
        figures[f"{key}_rate"] = k / n if n else None
        figures[f"{key}_ci95"] = wilson_interval(k, n)
    searched = mode != "greedy"
    ms = np.array([1000.0 * s for s, _ in phase.plans]) if phase.plans else None
    nodes = sum(k for _, k in phase.plans)
    return Row(split=split, agent=agent, mode=MODE_TITLES.get(mode, mode), oracle=mode in ("oracle", "control"),
               given=given, episodes=n, interval=f"wilson over {n} assemblies", **figures,
               nodes_per_success=nodes / counts["success"] if searched and counts["success"] else None,
               plan_ms_median=float(np.median(ms)) if searched and ms is not None else None,
               plan_ms_p90=float(np.percentile(ms, 90)) if searched and ms is not None else None,
               seconds=stats.seconds)


def _skipped(split: str, agent: str, mode: str, given: str, why: str) -> Row:
    return Row(split=split, agent=agent, mode=MODE_TITLES[mode], oracle=mode == "oracle", given=given, skipped=why)


def _greedy_given(policy) -> str:
    mode = getattr(policy, "mode", None)  # e.g. a BCPolicy's "plan" (its own model-only planner) or "greedy"
    own = f" (its mode={mode!r})" if isinstance(mode, str) else ""
    return f"its own act(obs, info){own}; info holds the env's action_mask"


def score_policy(policy, records: Sequence, split: str, agent: str, config: BenchmarkConfig) -> list[Row]:
    """The rows of ``policy`` on ``records`` in each of ``config.modes`` (skipped rows say why)."""
    from agents.bc_policy import RobotMismatchError

    env = make_env(records)
    try:
        check = getattr(policy, "check_robot", None)
        if callable(check):
            check(env.unwrapped.robot, f"split {split}")
    except RobotMismatchError as exc:
        return [_skipped(split, agent, m, "", str(exc)) for m in config.modes]
    rows = []
    for mode in config.modes:
        if mode == "greedy":
            agent_, given = policy, _greedy_given(policy)
        elif not has_probabilities(policy):
            rows.append(_skipped(split, agent, mode, "", f"{type(policy).__name__} has no probabilities(obs, "
                                 "states, masks) to order a search"))
            continue
        elif mode == "model-only":
            agent_, given = model_only_agent(policy, config)
        else:
            agent_, given = oracle_agent(policy, env, config)
        phase = PhasePolicy(agent_, mode)
        rows.append(_row(split, agent, mode, given, _run(phase, env, records, config), phase))
    env.close()
    return rows


def score_control(records: Sequence, split: str, config: BenchmarkConfig) -> Row:
    """The control row: masked-random + oracle search (PRIVILEGED)."""
    env = make_env(records)
    agent, given = control_agent(env, config)
    phase = PhasePolicy(agent, "control")
    row = _row(split, "masked-random", "control", given, _run(phase, env, records, config), phase)
    env.close()
    return dataclasses.replace(row, mode=MODE_TITLES["oracle"])


def _mean(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def over_seeds(per_seed: Sequence[Sequence[Row]], seeds: Sequence[int]) -> list[Row]:
    """Rows of several training seeds (one list per seed, the same modes in order) merged: the mean of each
    rate with a t interval over the seeds (cut to [0, 1]), means of the plan figures, each seed's rates and
    their Wilson intervals over the assemblies kept (``per_seed``)."""
    out = []
    for rows in zip(*per_seed, strict=True):
        first = rows[0]
        if any(r.skipped is not None for r in rows):
            out.append(next(r for r in rows if r.skipped is not None))
            continue
        figures = {}
        for key in _RATES:
            mean, lo, hi = t_interval([getattr(r, f"{key}_rate") for r in rows])
            figures[f"{key}_rate"], figures[f"{key}_ci95"] = mean, (max(0.0, lo), min(1.0, hi))
        kept = tuple({"seed": s, **{f"{k}_{f}": getattr(r, f"{k}_{f}") for k in _RATES for f in ("rate", "ci95")},
                      "interval": r.interval} for s, r in zip(seeds, rows, strict=True))
        out.append(Row(split=first.split, agent=first.agent, mode=first.mode, oracle=first.oracle, given=first.given,
                       episodes=first.episodes, interval=f"t over {len(rows)} training seeds", **figures,
                       nodes_per_success=_mean([r.nodes_per_success for r in rows]),
                       plan_ms_median=_mean([r.plan_ms_median for r in rows]),
                       plan_ms_p90=_mean([r.plan_ms_p90 for r in rows]), per_seed=kept,
                       seconds=sum(r.seconds for r in rows)))
    return out

