"""Evaluation metrics of the thesis (Sec. 5.2).

Sequence prediction
    * step-by-step: per part node, the model probability vs the multi-hot expert target over all expert
      states; precision/recall at a threshold (Eq. 5.1-5.2) and the area under the precision-recall curve
      (:func:`step_pr_auc`, computed as average precision, the step-wise integral that sklearn's
      ``average_precision_score`` implements). Reported per assembly size and macro-averaged over sizes
      (:func:`step_pr_auc_by_size`).
    * complete-sequence (information retrieval): RET = planned sequences with their sequence scores,
      REL = the expert's complete sequences. Sweeping the sequence-score threshold gives IR-precision
      ``|RET_d & REL| / |RET_d|`` and IR-recall ``|RET_d & REL| / |REL|`` (Eq. 5.3-5.4);
      :func:`ir_pr_auc` integrates that curve (average precision with the |REL| denominator, so relevant
      sequences never retrieved cost recall).
    * Precision@k (Eq. 5.5-5.6): ``|TOP(k') & REL| / k'`` with ``k' = min(k, |RET|)``, undefined (None) when
      ``|REL| < k``.

Feasibility prediction
    * ROC AUC (:func:`roc_auc`; feasible = positive), overall or against each kind of infeasibility
      separately (:func:`roc_auc_per_kind`).

Validity prediction
    * the error of predicted validity tables against the simulator's, per fact and per state
      (:func:`validity_table_errors`).

``retrieved`` arguments accept items with ``.sequence`` and ``.score`` (a
:class:`~agents.search.PlannedSequence`) or ``(sequence, score)`` pairs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "precision_recall_at",
    "step_pr_auc",
    "step_pr_auc_by_size",
    "ir_precision_recall_curve",
    "ir_pr_auc",
    "precision_at_k",
    "roc_auc",
    "roc_auc_per_kind",
    "validity_table_errors",
    "SequenceMetrics",
    "sequence_metrics",
    "SizeReport",
    "aggregate_by_size",
    "mean_std",
    "as_jsonable",
]


def precision_recall_at(y_true: Sequence[float], y_prob: Sequence[float], threshold: float = 0.5):
    """Precision and recall of ``y_prob >= threshold`` against binary ``y_true`` (Eq. 5.1-5.2).

    Returns ``(precision, recall)``; a ratio with a zero denominator is ``nan``.
    """
    t = np.asarray(y_true, dtype=bool)
    p = np.asarray(y_prob, dtype=float) >= threshold
    tp = float(np.sum(t & p))
    fp = float(np.sum(~t & p))
    fn = float(np.sum(t & ~p))
    prec = tp / (tp + fp) if tp + fp else float("nan")
    rec = tp / (tp + fn) if tp + fn else float("nan")
    return prec, rec


def step_pr_auc(y_true: Sequence[float], y_prob: Sequence[float]) -> float:
    """Area under the step-by-step precision-recall curve (average precision); ``nan`` without positives."""
    t = np.asarray(y_true, dtype=float).ravel()
    p = np.asarray(y_prob, dtype=float).ravel()
    if t.size == 0 or not np.any(t > 0.5):
        return float("nan")
    from sklearn.metrics import average_precision_score  # on use: importing sklearn takes seconds

    return float(average_precision_score(t > 0.5, p))


def step_pr_auc_by_size(sizes: Sequence[int], y_true: Sequence[float], y_prob: Sequence[float]):
    """Step-by-step PR AUC per assembly size and their macro average.

    :param sizes: (K,) assembly size of each part-node sample.
    :param y_true: (K,) expert target of each sample.
    :param y_prob: (K,) model probability of each sample.
    :return: ``(per_size: dict[int, float], macro: float)``.
    """
    s = np.asarray(sizes)
    t = np.asarray(y_true, dtype=float)
    p = np.asarray(y_prob, dtype=float)
    per = {int(n): step_pr_auc(t[s == n], p[s == n]) for n in np.unique(s)}
    vals = [v for v in per.values() if not np.isnan(v)]
    return per, (float(np.mean(vals)) if vals else float("nan"))


def _pairs(retrieved) -> list[tuple[tuple[int, ...], float]]:
    out = []
    for item in retrieved:
        if hasattr(item, "sequence"):
            out.append((tuple(int(x) for x in item.sequence), float(item.score)))
        else:
            seq, score = item
            out.append((tuple(int(x) for x in seq), float(score)))
    return out


def _ranked(retrieved) -> list[tuple[tuple[int, ...], float]]:
    """Retrieved pairs sorted by score, best first (stable, duplicates dropped)."""
    seen = set()
    out = []
    for seq, score in sorted(_pairs(retrieved), key=lambda x: -x[1]):
        if seq not in seen:
            seen.add(seq)
            out.append((seq, score))
    return out


def ir_precision_recall_curve(retrieved, relevant: Iterable[Sequence[int]]):
    """IR precision and recall at every distinct sequence-score threshold, highest threshold first.

    :return: ``(precision, recall, thresholds)`` arrays of equal length (empty when nothing is retrieved).
    """
    rel = {tuple(int(x) for x in s) for s in relevant}
    ranked = _ranked(retrieved)
    if not ranked or not rel:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    scores = np.array([s for _, s in ranked])
    hit = np.array([seq in rel for seq, _ in ranked], dtype=float)
    cum = np.cumsum(hit)
    # last index of each distinct score (scores are sorted descending)
    last = np.flatnonzero(np.r_[scores[1:] != scores[:-1], True])
    n_ret = last + 1.0
    prec = cum[last] / n_ret
    rec = cum[last] / len(rel)
    return prec, rec, scores[last]


def ir_pr_auc(retrieved, relevant: Iterable[Sequence[int]]) -> float | None:
    """Area under the IR precision-recall curve over the sequence-score threshold.

    ``sum_k (R_k - R_{k-1}) P_k`` over distinct thresholds (R_0 = 0): average precision whose recall is
    relative to all of REL. 0 when nothing relevant is retrieved, None when REL is empty.
    """
    rel = [tuple(s) for s in relevant]
    if not rel:
        return None
    prec, rec, _ = ir_precision_recall_curve(retrieved, rel)
    if prec.size == 0:
        return 0.0
    return float(np.sum(np.diff(np.r_[0.0, rec]) * prec))


def precision_at_k(retrieved, relevant: Iterable[Sequence[int]], k: int) -> float | None:
    """Precision@k (Eq. 5.5-5.6) with ``k' = min(k, |RET|)``; None when ``|REL| < k``; 0 when RET is empty."""
    rel = {tuple(int(x) for x in s) for s in relevant}
    if len(rel) < k:
        return None
    ranked = _ranked(retrieved)
    kk = min(k, len(ranked))
    if kk == 0:
        return 0.0
    return sum(seq in rel for seq, _ in ranked[:kk]) / kk


def roc_auc(labels: Sequence[int], scores: Sequence[float]) -> float:
    """ROC AUC of ``scores`` for binary ``labels`` (feasible = 1); ``nan`` with a single class."""
    y = np.asarray(labels).astype(int)
    if y.size == 0 or y.min() == y.max():
        return float("nan")
    from sklearn.metrics import roc_auc_score  # on use: importing sklearn takes seconds

    return float(roc_auc_score(y, np.asarray(scores, dtype=float)))


def roc_auc_per_kind(scores: Sequence[float], labels: Sequence[int], kinds: Sequence[str]) -> dict[str, float]:
    """ROC AUC of the feasible items against only the infeasible ones of each kind.

    :param scores: feasibility scores (higher = more likely feasible).
    :param labels: 1 = feasible, 0 = infeasible.
    :param kinds: each item's kind, ``"feasible"`` for the feasible ones (e.g.
        :func:`experts.infeasibility_kinds`).
    :returns: ``{kind: ROC AUC}`` for every kind but ``"feasible"``, in sorted order (``nan`` for a kind
        when there are no feasible items).
    """
    s, y, k = np.asarray(scores), np.asarray(labels), np.asarray(kinds)
    return {kind: roc_auc(y[(k == kind) | (y == 1)], s[(k == kind) | (y == 1)])
            for kind in sorted(set(k.tolist())) if kind != "feasible"}


# --------------------------------------------------------------------------------------- aggregation
@dataclass
class SequenceMetrics:
    """Complete-sequence metrics of one assembly.

    :param num_parts: assembly size.
    :param auc: IR PR AUC (None when REL is empty).
    :param p_at_k: ``{k: P@k or None}``.
    :param num_retrieved: |RET|.
    :param num_relevant: |REL|.
    :param top1_relevant: whether the top-ranked sequence is an expert sequence.
    :param scores: scores of the retrieved sequences, best first.
    :param hits: whether each of those is relevant.
    """

    num_parts: int
    auc: float | None
    p_at_k: dict[int, float | None]
    num_retrieved: int
    num_relevant: int
    top1_relevant: bool
    scores: list[float] = field(default_factory=list)
    hits: list[bool] = field(default_factory=list)


def sequence_metrics(num_parts: int, retrieved, relevant: Iterable[Sequence[int]],
                     ks: Iterable[int] = range(1, 11)) -> SequenceMetrics:
    """All complete-sequence metrics of one assembly."""
    rel = [tuple(int(x) for x in s) for s in relevant]
    rels = set(rel)
    ranked = _ranked(retrieved)
    return SequenceMetrics(
        num_parts=int(num_parts),
        auc=ir_pr_auc(ranked, rel),
        p_at_k={int(k): precision_at_k(ranked, rel, int(k)) for k in ks},
        num_retrieved=len(ranked),
        num_relevant=len(rels),
        top1_relevant=bool(ranked) and ranked[0][0] in rels,
        scores=[s for _, s in ranked],
        hits=[seq in rels for seq, _ in ranked],
    )


@dataclass
class SizeReport:
    """Metrics of all evaluated assemblies of one size.

    :param num_parts: size.
    :param num_assemblies: number of assemblies evaluated.
    :param seq_auc: mean per-assembly complete-sequence PR AUC.
    :param seq_auc_pooled: PR AUC of all (score, hit) pairs of the size pooled, recall over sum |REL|.
    :param p_at_k: ``{k: mean P@k over assemblies with |REL| >= k}`` (None when there are none).
    :param p_at_k_count: number of assemblies entering each P@k.
    :param top1_hit_rate: fraction of assemblies whose top-ranked sequence is an expert sequence.
    :param mean_retrieved: mean |RET|.
    :param mean_relevant: mean |REL|.
    :param curve: pooled ``(precision, recall)`` lists for plotting.
    """

    num_parts: int
    num_assemblies: int
    seq_auc: float
    seq_auc_pooled: float
    p_at_k: dict[int, float | None]
    p_at_k_count: dict[int, int]
    top1_hit_rate: float
    mean_retrieved: float
    mean_relevant: float
    curve: tuple[list[float], list[float]] = ((), ())


def aggregate_by_size(items: Iterable[SequenceMetrics]) -> dict[int, SizeReport]:
    """Per-size aggregation of :class:`SequenceMetrics` (assemblies with empty REL are skipped)."""
    groups: dict[int, list[SequenceMetrics]] = {}
    for m in items:
        if m.num_relevant:
            groups.setdefault(m.num_parts, []).append(m)
    out = {}
    for n in sorted(groups):
        ms = groups[n]
        ks = sorted({k for m in ms for k in m.p_at_k})
        pk, pc = {}, {}
        for k in ks:
            vals = [m.p_at_k[k] for m in ms if m.p_at_k.get(k) is not None]
            pk[k] = float(np.mean(vals)) if vals else None
            pc[k] = len(vals)
        scores = np.array([s for m in ms for s in m.scores])
        hits = np.array([h for m in ms for h in m.hits], dtype=float)
        total_rel = sum(m.num_relevant for m in ms)
        prec, rec, pooled = _pooled_curve(scores, hits, total_rel)
        out[n] = SizeReport(
            num_parts=n,
            num_assemblies=len(ms),
            seq_auc=float(np.mean([m.auc for m in ms])),
            seq_auc_pooled=pooled,
            p_at_k=pk,
            p_at_k_count=pc,
            top1_hit_rate=float(np.mean([m.top1_relevant for m in ms])),
            mean_retrieved=float(np.mean([m.num_retrieved for m in ms])),
            mean_relevant=float(np.mean([m.num_relevant for m in ms])),
            curve=(prec.tolist(), rec.tolist()),
        )
    return out


def _pooled_curve(scores: np.ndarray, hits: np.ndarray, total_rel: int):
    if scores.size == 0 or total_rel == 0:
        return np.zeros(0), np.zeros(0), 0.0
    order = np.argsort(-scores, kind="stable")
    s, h = scores[order], hits[order]
    cum = np.cumsum(h)
    last = np.flatnonzero(np.r_[s[1:] != s[:-1], True])
    prec = cum[last] / (last + 1.0)
    rec = cum[last] / total_rel
    return prec, rec, float(np.sum(np.diff(np.r_[0.0, rec]) * prec))


def validity_table_errors(pairs: Iterable[tuple], max_state_parts: int = 12) -> dict[str, float]:
    """Errors of predicted validity tables (e.g. a learned validity model's
    :meth:`~agents.validity_model.ValidityModel.predict_table`) against the simulator's.

    * per fact: the reachability of each grasp-variant slot of the prediction (a slot the true table lacks
      counts as wrong when predicted reachable), and, for each truly reachable variant, whether each other
      part blocks it;
    * per state: the valid-action sets of every state of every assembly of at most ``max_state_parts``
      parts (every part in every state).

    :param pairs: ``(predicted, true)`` :class:`~asp_gym.core.ValidityTable` pairs, one per assembly; the
        prediction has at least the true table's variant slots.
    :param max_state_parts: largest assembly whose ``2**N`` states are compared.
    :returns: ``{"fact_error": ..., "state_error": ...}``, each a share in [0, 1] (0 when nothing was compared).
    """
    fact_wrong = fact_total = state_wrong = state_total = 0
    for pred, truth in pairs:
        n, kt = truth.reachable.shape
        reach_t = np.asarray(truth.reachable, bool)
        reach_p = np.asarray(pred.reachable, bool)
        fact_wrong += int((reach_p[:, :kt] != reach_t).sum() + reach_p[:, kt:].sum())
        fact_total += int(reach_p.size)
        bits = np.arange(n, dtype=np.int64)
        bt = (np.asarray(truth.blocked_by, np.int64)[:, :, None] >> bits) & 1
        bp = (np.asarray(pred.blocked_by, np.int64)[:, :kt, None] >> bits) & 1
        mask = reach_t[:, :, None] & ~np.eye(n, dtype=bool)[:, None, :]  # blocking matters for reachable variants
        fact_wrong += int((bt != bp)[mask].sum())
        fact_total += int(mask.sum())
        if n <= max_state_parts:
            states = np.arange(1 << n)
            t = truth.valid_action_masks(states)
            state_wrong += int((pred.valid_action_masks(states) != t).sum())
            state_total += t.size
    return {"fact_error": fact_wrong / max(fact_total, 1), "state_error": state_wrong / max(state_total, 1)}


def mean_std(values: Iterable[float | None]) -> tuple[float, float]:
    """Mean and standard deviation of the non-None values (nan, nan when there are none)."""
    v = [float(x) for x in values if x is not None and not np.isnan(x)]
    if not v:
        return float("nan"), float("nan")
    return float(np.mean(v)), float(np.std(v))


def as_jsonable(obj):
    """Dataclasses / numpy values and arrays -> plain JSON types (dict keys become strings, NaN None)."""
    if hasattr(obj, "__dataclass_fields__"):
        return {k: as_jsonable(getattr(obj, k)) for k in obj.__dataclass_fields__}
    if isinstance(obj, Mapping):
        return {str(k): as_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return as_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return as_jsonable(obj.item())
    if isinstance(obj, float) and np.isnan(obj):
        return None
    return obj
