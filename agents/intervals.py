"""Confidence intervals of benchmark figures, written once.

* :func:`wilson_interval` -- a rate over test assemblies (``k`` successes of ``n`` episodes): the Wilson
  score interval (Wilson 1927), which stays inside [0, 1] and is sensible at 0 and at ``n`` successes,
  where the normal approximation collapses to a point::

      centre = (p + z^2 / 2n) / (1 + z^2 / n)
      half   = z * sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)          p = k / n

* :func:`t_interval` -- a mean over a few training seeds: Student's t interval
  ``mean +- t_{(1+c)/2, m-1} * s / sqrt(m)`` with ``s`` the sample standard deviation of the ``m`` values.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from statistics import NormalDist

from asp_gym.checks import check_float, check_int

__all__ = ["wilson_interval", "t_interval"]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval ``(low, high)`` of the rate ``successes / trials``.

    :param successes: number of successes k (0 <= k <= trials).
    :param trials: number of trials n (None interval when 0).
    :param confidence: the coverage (0.95: z = 1.95996).
    """
    check_int("wilson_interval.trials", trials, lo=0)
    check_int("wilson_interval.successes", successes, lo=0, hi=trials, hint="at most trials")
    check_float("wilson_interval.confidence", confidence, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    if trials == 0:
        return None
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    n, p = float(trials), successes / trials
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def t_interval(values: Iterable[float], confidence: float = 0.95) -> tuple[float, float, float] | None:
    """``(mean, low, high)``: Student's t interval of the mean of ``values`` (e.g. one rate per training
    seed); with one value the interval is that value (no spread to estimate), with none None.

    :param values: the per-seed values.
    :param confidence: the coverage.
    """
    from scipy.stats import t as student_t

    check_float("t_interval.confidence", confidence, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    v = [float(x) for x in values]
    if not v:
        return None
    mean = math.fsum(v) / len(v)
    if len(v) == 1:
        return mean, mean, mean
    s = math.sqrt(math.fsum((x - mean) ** 2 for x in v) / (len(v) - 1))
    half = float(student_t.ppf(0.5 + confidence / 2, len(v) - 1)) * s / math.sqrt(len(v))
    return mean, mean - half, mean + half
