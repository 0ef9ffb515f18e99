"""Evaluation: policies acting in the env, and planners against the expert on labelled records.

* :func:`evaluate` runs any policy (``act(obs, info) -> int``) for episodes of ``AssemblySeq-v0`` and
  counts successes, dead ends and invalid actions (:class:`EpisodeStats`);
* :func:`evaluate_records` plans every feasible record with a :class:`~agents.bc_policy.BCPolicy` and
  computes, per assembly size, the thesis's sequence-prediction metrics (Sec. 5.2.1,
  :class:`PlanningReport`):

* step-by-step PR AUC over all expert states (every real part node of every state on some complete
  expert sequence; targets = expert actions);
* complete-sequence IR PR AUC and Precision@k of the planned sequences (Algorithm 1, threshold 0.5 by
  default) against the expert's complete sequences;

plus the planning time per assembly and, optionally, whether the top-ranked planned sequence succeeds
when replayed through ``AssemblySeq-v0`` (or through the record's validity table, the same pure core).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents import metrics as M
from agents.search import DEFAULT_THRESHOLDS

__all__ = ["EpisodeStats", "evaluate", "PlanningReport", "evaluate_records", "replay_sequence"]


@dataclass
class PlanningReport:
    """Metrics of one evaluation (see :func:`evaluate_records`).

    :param by_size: ``{n: {...}}`` with ``num_assemblies``, ``seq_auc``, ``seq_auc_pooled``, ``step_auc``,
        ``p_at_k`` (dict), ``p_at_k_count``, ``top1_hit_rate``, ``replay_success``, ``plan_ms_median``,
        ``plan_ms_p90``, ``mean_retrieved``, ``mean_relevant``, ``no_sequence_rate`` and, with step metrics,
        the step-level error breakdown at the planner threshold over the expert states:
        ``missed_expert_rate`` (expert actions below the threshold), ``dead_end_pass_rate`` (valid actions
        that lead to a dead end, passing it) and ``invalid_pass_rate`` (invalid actions passing it).
    :param step_auc_macro: macro average of the per-size step AUCs.
    :param seq_auc_macro: macro average of the per-size complete-sequence AUCs.
    :param replay_success: overall fraction of assemblies whose top-ranked sequence succeeded.
    :param curves: ``{n: (precision list, recall list)}`` pooled IR PR curves (for plotting).
    :param seconds: wall time [s].
    """

    by_size: dict[int, dict[str, Any]] = field(default_factory=dict)
    step_auc_macro: float = float("nan")
    seq_auc_macro: float = float("nan")
    replay_success: float | None = None
    curves: dict[int, tuple[list[float], list[float]]] = field(default_factory=dict)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return M.as_jsonable({
            "by_size": self.by_size, "step_auc_macro": self.step_auc_macro, "seq_auc_macro": self.seq_auc_macro,
            "replay_success": self.replay_success, "seconds": self.seconds,
        })


def replay_sequence(env, assembly, sequence: Sequence[int]) -> tuple[bool, str | None]:
    """Reset ``env`` on ``assembly`` and step ``sequence``; returns ``(success, failure reason)``."""
    obs, info = env.reset(options={"assembly": assembly})
    for a in sequence:
        obs, _, term, trunc, info = env.step(int(a))
        if term or trunc:
            break
    return bool(info.get("is_success")), info.get("failure")


@dataclass
class EpisodeStats:
    """Outcome of :func:`evaluate`.

    :param episodes: number of episodes run.
    :param success_rate: fraction of episodes that placed every part.
    :param dead_end_rate: fraction that ended with a valid placement leaving no valid action.
    :param invalid_rate: fraction that ended with an invalid action (any other failure).
    :param mean_steps: mean number of env steps per episode.
    :param failures: count of each ``info["failure"]`` reason.
    :param by_size: ``{num_parts: {"episodes", "success_rate", "dead_end_rate", "invalid_rate"}}``.
    :param seconds: wall time [s].
    :param mean_act_ms: mean time of one ``act`` call [ms].
    """

    episodes: int
    success_rate: float
    dead_end_rate: float
    invalid_rate: float
    mean_steps: float
    failures: dict[str, int] = field(default_factory=dict)
    by_size: dict[int, dict[str, float]] = field(default_factory=dict)
    seconds: float = 0.0
    mean_act_ms: float = 0.0

    def summary(self) -> str:
        return (f"{self.episodes} episodes: success {self.success_rate:.3f}, dead end {self.dead_end_rate:.3f}, "
                f"invalid {self.invalid_rate:.3f}, {self.mean_steps:.2f} steps/episode")


def evaluate(policy, env, episodes: int | None = 100, *, assemblies: Iterable | None = None,
             seed: int | None = 0, progress: bool = False) -> EpisodeStats:
    """Run ``policy`` in ``env`` and measure success, dead ends and steps.

    :param policy: any object with ``act(obs, info) -> int`` (``reset(seed=...)`` is called when present).
    :param env: an ``AssemblySeq-v0`` env (wrapped or not).
    :param episodes: number of episodes from the env's own assembly source (ignored with ``assemblies``).
    :param assemblies: optional explicit assemblies, one episode each (``options={"assembly": a}``).
    :param seed: episode ``i`` resets with ``seed + i`` (None: unseeded).
    :param progress: show a tqdm progress bar of the episodes (on stderr).
    :raises agents.RobotMismatchError: when the policy was trained for another robot than the env's.
    """
    if not callable(getattr(policy, "act", None)):
        raise TypeError(f"evaluate: {type(policy).__name__} has no act(obs, info) method")
    check = getattr(policy, "check_robot", None)
    env_robot = getattr(getattr(env, "unwrapped", env), "robot", None)
    if callable(check) and env_robot is not None:
        check(env_robot)  # a learned policy knows the robot it was trained for
    items = list(assemblies) if assemblies is not None else [None] * int(episodes or 0)
    success = dead = invalid = steps = 0
    failures: Counter[str] = Counter()
    per: dict[int, Counter] = {}
    act_time, act_calls = 0.0, 0
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    for i, asm in enumerate(tqdm(items, desc="evaluate episodes", unit="episode", leave=False, disable=not progress)):
        opts = {"assembly": asm} if asm is not None else None
        obs, info = env.reset(seed=None if seed is None else seed + i, options=opts)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            try:
                reset(seed=None if seed is None else seed + i)
            except TypeError:
                reset()
        n = int(info.get("num_parts", np.asarray(obs["part_mask"]).sum()))
        done = False
        while not done:
            ta = time.perf_counter()
            a = policy.act(obs, info)
            act_time += time.perf_counter() - ta
            act_calls += 1
            obs, _, term, trunc, info = env.step(int(a))
            steps += 1
            done = term or trunc
        c = per.setdefault(n, Counter())
        c["episodes"] += 1
        if info.get("is_success"):
            success += 1
            c["success"] += 1
        else:
            reason = info.get("failure") or ("truncated" if trunc else "unknown")
            failures[reason] += 1
            if reason == "dead_end":
                dead += 1
                c["dead_end"] += 1
            else:
                invalid += 1
                c["invalid"] += 1
    k = max(len(items), 1)
    by_size = {
        n: {"episodes": c["episodes"], "success_rate": c["success"] / c["episodes"],
            "dead_end_rate": c["dead_end"] / c["episodes"], "invalid_rate": c["invalid"] / c["episodes"]}
        for n, c in sorted(per.items())
    }
    return EpisodeStats(
        episodes=len(items), success_rate=success / k, dead_end_rate=dead / k, invalid_rate=invalid / k,
        mean_steps=steps / k, failures=dict(failures), by_size=by_size, seconds=time.perf_counter() - t0,
        mean_act_ms=1000.0 * act_time / max(act_calls, 1),
    )


def evaluate_records(
    policy,
    records: Iterable,
    *,
    search=None,
    ks: Iterable[int] = range(1, 11),
    replay: str | None = "table",
    env=None,
    step_metrics: bool = True,
    max_relevant: int = 100_000,
    progress: bool = False,
    validate: bool = False,
) -> PlanningReport:
    """Plan every feasible record and compare with the expert.

    :param policy: a :class:`~agents.bc_policy.BCPolicy`.
    :param records: labelled records (``.assembly``, ``.solution``, ``.feasible``, optionally ``.table``);
        infeasible ones are skipped.
    :param search: the planner's :class:`~agents.search.SearchConfig` (default: the policy's, with every
        sequence returned, ``max_sequences=None``, the thesis's setting).
    :param ks: the k of Precision@k.
    :param replay: ``"env"`` (replay the top sequence through ``env``), ``"table"`` (through the record's
        validity table, the env's pure core) or None.
    :param env: the env for ``replay="env"`` (default: a fresh ``AssemblySeq-v0`` sized to the records).
    :param step_metrics: compute the step-by-step AUC.
    :param max_relevant: assemblies with more expert sequences than this are skipped (REL is enumerated).
    :param progress: tqdm progress bar.
    :param validate: prune the planner with each record's validity table (not the thesis's setting).
    """
    t0 = time.perf_counter()
    cfg = search if search is not None else dataclasses.replace(policy.search, max_sequences=None)
    head = cfg.head or policy.head
    threshold = cfg.threshold if cfg.threshold is not None else DEFAULT_THRESHOLDS[head]
    cfg = dataclasses.replace(cfg, head=head, threshold=threshold)
    recs = [r for r in records if r.feasible]
    ks = list(ks)
    if replay == "env" and env is None:
        import gymnasium as gym

        import asp_gym  # noqa: F401

        env = gym.make("AssemblySeq-v0", max_parts=max(24, max((r.num_parts for r in recs), default=7)),
                       robot=getattr(policy, "robot", None))
    elif replay == "env" and callable(getattr(policy, "check_robot", None)):
        policy.check_robot(env.unwrapped.robot)
    it = recs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(recs, desc="evaluate", leave=False)
    seq_items: list[M.SequenceMetrics] = []
    step_sizes: list[np.ndarray] = []
    step_true: list[np.ndarray] = []
    step_prob: list[np.ndarray] = []
    plan_ms: dict[int, list[float]] = {}
    replays: dict[int, list[bool]] = {}
    empty: dict[int, list[bool]] = {}
    errors: dict[int, np.ndarray] = {}  # per size: [expert, missed, dead-end, passed, invalid, passed]
    for rec in it:
        sol = rec.solution
        n = int(rec.num_parts)
        if int(sol.num_sequences) > max_relevant:
            continue
        a = rec.assembly
        tp = time.perf_counter()
        table = getattr(rec, "table", None) or sol.table
        plans = policy.plan(a, cfg, validate=table if validate else None)
        plan_ms.setdefault(n, []).append(1000.0 * (time.perf_counter() - tp))
        rel = list(sol.sequences())
        seq_items.append(M.sequence_metrics(n, plans, rel, ks))
        empty.setdefault(n, []).append(len(plans) == 0)
        if replay is not None:
            ok = False
            if plans:
                if replay == "env":
                    ok, _ = replay_sequence(env, a, plans[0].sequence)
                else:
                    ok = table.is_valid_sequence(plans[0].sequence)
            replays.setdefault(n, []).append(ok)
        if step_metrics:
            states = [int(s) for s in sol.expert_states()]
            if head == "network":
                probs = plan_probs = policy.probabilities(a, states, head=head)
            else:  # the thesis's step metric is of the network; the error breakdown of what is followed
                probs = policy.probabilities(a, states, head="network")
                plan_probs = policy.probabilities(a, states, head=head)
            bits = np.array([[(int(sol.expert_action_mask(s)) >> i) & 1 for i in range(n)] for s in states])
            step_sizes.append(np.full(probs.size, n))
            step_true.append(bits.ravel())
            step_prob.append(probs.ravel())
            valid = table.valid_action_masks(np.asarray(states, dtype=np.int64)).astype(np.int64)
            placed = np.array([[(s >> i) & 1 for i in range(n)] for s in states])
            passed = plan_probs >= threshold  # what the planner follows
            c = errors.setdefault(n, np.zeros(6, dtype=np.int64))
            for k, cls in enumerate((bits == 1, (bits == 0) & (valid == 1) & (placed == 0),
                                     (bits == 0) & (valid == 0) & (placed == 0))):
                c[2 * k] += int(cls.sum())
                c[2 * k + 1] += int((cls & (passed if k else ~passed)).sum())
    agg = M.aggregate_by_size(seq_items)
    rep = PlanningReport()
    step_per: dict[int, float] = {}
    if step_metrics and step_sizes:
        step_per, rep.step_auc_macro = M.step_pr_auc_by_size(
            np.concatenate(step_sizes), np.concatenate(step_true), np.concatenate(step_prob))
    for n, sr in agg.items():
        times = np.array(plan_ms.get(n, [np.nan]))
        rep.by_size[n] = {
            "num_assemblies": sr.num_assemblies,
            "seq_auc": sr.seq_auc,
            "seq_auc_pooled": sr.seq_auc_pooled,
            "step_auc": step_per.get(n, float("nan")),
            "p_at_k": sr.p_at_k,
            "p_at_k_count": sr.p_at_k_count,
            "top1_hit_rate": sr.top1_hit_rate,
            "replay_success": float(np.mean(replays[n])) if n in replays else None,
            "plan_ms_median": float(np.median(times)),
            "plan_ms_p90": float(np.percentile(times, 90)),
            "mean_retrieved": sr.mean_retrieved,
            "mean_relevant": sr.mean_relevant,
            "no_sequence_rate": float(np.mean(empty.get(n, [0]))),
        }
        if n in errors:
            c = errors[n]
            rep.by_size[n].update({
                "missed_expert_rate": float(c[1] / c[0]) if c[0] else float("nan"),
                "dead_end_pass_rate": float(c[3] / c[2]) if c[2] else float("nan"),
                "invalid_pass_rate": float(c[5] / c[4]) if c[4] else float("nan"),
            })
        rep.curves[n] = sr.curve
    if agg:
        rep.seq_auc_macro = float(np.mean([v["seq_auc"] for v in rep.by_size.values()]))
    if replays:
        allr = [x for v in replays.values() for x in v]
        rep.replay_success = float(np.mean(allr))
    rep.seconds = time.perf_counter() - t0
    return rep
