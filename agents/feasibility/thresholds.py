"""Decision thresholds for feasibility scores: without infeasible examples (a quantile of feasible
scores), or the thesis's selection on a validation set of both classes."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["quantile_threshold", "balanced_threshold", "rates"]


def quantile_threshold(feasible_scores: Sequence[float], keep_rate: float) -> float:
    """The threshold that keeps about ``keep_rate`` of feasible assemblies: the ``1 - keep_rate`` quantile
    of held-out feasible scores (scores ``>=`` it are predicted feasible).

    :raises ValueError: without scores, or with ``keep_rate`` outside (0, 1).
    """
    s = np.asarray(feasible_scores, dtype=np.float64)
    if s.size == 0:
        raise ValueError("quantile_threshold: no feasible validation scores (hold out some feasible records)")
    if not 0.0 < keep_rate < 1.0:
        raise ValueError(f"quantile_threshold: keep_rate={keep_rate} must be in (0, 1)")
    return float(np.quantile(s, 1.0 - keep_rate, method="lower"))


def balanced_threshold(scores: Sequence[float], feasible: Sequence[bool]) -> float:
    """The threshold with the best balanced accuracy (mean of the two classes' recalls) on a validation set
    of both classes (the thesis's model selection, Sec. 4.5.1).

    :raises ValueError: unless both classes are present.
    """
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(feasible, dtype=bool)
    if y.all() or not y.any():
        raise ValueError("balanced_threshold: the validation set needs feasible and infeasible assemblies")
    cands = np.unique(s)
    best, best_t = -1.0, float(cands[0])
    for t in cands:
        keep = s >= t
        bacc = 0.5 * (keep[y].mean() + (~keep[~y]).mean())
        if bacc > best:
            best, best_t = bacc, float(t)
    return best_t


def rates(scores: Sequence[float], feasible: Sequence[bool], threshold: float) -> dict[str, float]:
    """``{"feasible_kept", "infeasible_rejected", "accuracy", "balanced_accuracy"}`` of ``score >= threshold``
    (nan for a class that is absent)."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(feasible, dtype=bool)
    keep = s >= threshold
    kept = float(keep[y].mean()) if y.any() else float("nan")
    rej = float((~keep[~y]).mean()) if (~y).any() else float("nan")
    return {"feasible_kept": kept, "infeasible_rejected": rej, "accuracy": float((keep == y).mean()),
            "balanced_accuracy": float(np.nanmean([kept, rej]))}
