"""Evaluation of a :class:`~agents.planner.BCPolicy` against the expert on labelled records.

One call computes, per assembly size, the thesis's sequence-prediction metrics (Sec. 5.2.1):

* step-by-step PR AUC over all expert states (every real part node of every state on some complete
  expert sequence; targets = expert actions);
* complete-sequence IR PR AUC and Precision@k of the planned sequences (Algorithm 1, threshold 0.5 by
  default) against the expert's complete sequences;

plus the planning time per assembly and, optionally, whether the top-ranked planned sequence succeeds
when replayed through ``AssemblySeq-v0`` (or through the record's validity table, the same pure core).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents import metrics as M

__all__ = ["EvaluationReport", "evaluate_records", "replay_sequence"]


@dataclass
class EvaluationReport:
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


def _replay_table(table, sequence: Sequence[int]) -> bool:
    s = 0
    for a in sequence:
        if not table.is_valid(s, int(a)):
            return False
        s |= 1 << int(a)
    return s == table.full_state


def evaluate_records(
    policy,
    records: Iterable,
    *,
    threshold: float | None = None,
    max_sequences: int | None = None,
    time_budget: float | None = None,
    ks: Iterable[int] = range(1, 11),
    replay: str | None = "table",
    env=None,
    step_metrics: bool = True,
    max_relevant: int = 100_000,
    progress: bool = False,
    validate: bool = False,
    fallback_thresholds: Sequence[float] = (),
) -> EvaluationReport:
    """Plan every feasible record and compare with the expert.

    :param policy: a :class:`~agents.planner.BCPolicy`.
    :param records: labelled records (``.assembly``, ``.solution``, ``.feasible``, optionally ``.table``);
        infeasible ones are skipped.
    :param threshold: planner threshold lambda (None: the policy's ``threshold``, else 0.5).
    :param max_sequences: planner cap (None: all sequences, the thesis's setting).
    :param time_budget: planner time budget per assembly [s].
    :param ks: the k of Precision@k.
    :param replay: ``"env"`` (replay the top sequence through ``env``), ``"table"`` (through the record's
        validity table, the env's pure core) or None.
    :param env: the env for ``replay="env"`` (default: a fresh ``AssemblySeq-v0`` sized to the records).
    :param step_metrics: compute the step-by-step AUC.
    :param max_relevant: assemblies with more expert sequences than this are skipped (REL is enumerated).
    :param progress: tqdm progress bar.
    :param validate: prune the planner with each record's validity table (not the thesis's setting).
    :param fallback_thresholds: planner fallback thresholds (not the thesis's setting).
    """
    t0 = time.perf_counter()
    if threshold is None:
        threshold = float(getattr(policy, "threshold", 0.5))
    recs = [r for r in records if r.feasible]
    ks = list(ks)
    if replay == "env" and env is None:
        import gymnasium as gym

        import asp_gym  # noqa: F401

        env = gym.make("AssemblySeq-v0", max_parts=max(24, max((r.num_parts for r in recs), default=7)))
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
        plans = policy.plan(a, threshold=threshold, max_sequences=max_sequences, time_budget=time_budget,
                            validate=table if validate else None, fallback_thresholds=fallback_thresholds)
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
                    ok = _replay_table(table, plans[0].sequence)
            replays.setdefault(n, []).append(ok)
        if step_metrics:
            states = [int(s) for s in sol.expert_states()]
            if getattr(policy, "head", "expert") == "expert":
                probs = plan_probs = policy.probabilities(a, states)
            else:  # the thesis's step metric is of the expert head; the error breakdown of what is followed
                probs = policy.probabilities(a, states, head="expert")
                plan_probs = policy.probabilities(a, states)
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
    rep = EvaluationReport()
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
