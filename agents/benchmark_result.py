"""What :func:`agents.benchmark` returns: one :class:`Row` per split, agent and mode, as JSON or Markdown."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from agents.metrics import as_jsonable

__all__ = ["Row", "BenchmarkResult", "TIMING_FIELDS"]

TIMING_FIELDS = ("plan_ms_median", "plan_ms_p90", "seconds")
"""The fields of a row that are wall times (they differ from run to run; everything else is reproducible)."""


@dataclass(frozen=True)
class Row:
    """The figures of one agent in one mode on one split.

    :param split: the split's name.
    :param agent: the agent's name (``"masked-random"`` for the control).
    :param mode: ``"greedy"``, ``"model-only search"`` or ``"oracle search"``.
    :param oracle: True when the agent reads the env's validity table (PRIVILEGED, not a learned figure).
    :param given: what the agent is given, in words.
    :param episodes: episodes run (one per assembly of the split).
    :param success_rate: fraction of episodes that placed every part (None when the row was skipped).
    :param dead_end_rate: fraction that ended in a dead end.
    :param invalid_rate: fraction that ended with an invalid action.
    :param success_ci95: 95% interval of ``success_rate`` (``[low, high]``; see ``interval``).
    :param dead_end_ci95: 95% interval of ``dead_end_rate``.
    :param invalid_ci95: 95% interval of ``invalid_rate``.
    :param interval: how the intervals were computed: ``"wilson over N assemblies"`` or
        ``"t over N training seeds"``.
    :param nodes_per_success: states evaluated by the searches per successful episode (search modes).
    :param plan_ms_median: median planning time per episode [ms] (search modes).
    :param plan_ms_p90: 90th percentile of it [ms].
    :param skipped: why the row has no figures (e.g. a policy without probabilities has no model-only
        search), else None.
    :param per_seed: for a trained agent, ``{"seed", "success_rate", "dead_end_rate", "invalid_rate"}``, their
        ``*_ci95`` and ``interval`` (Wilson over the assemblies) of
        each training seed.
    :param seconds: wall time of the row's episodes [s].
    """

    split: str
    agent: str
    mode: str
    oracle: bool
    given: str
    episodes: int = 0
    success_rate: float | None = None
    dead_end_rate: float | None = None
    invalid_rate: float | None = None
    success_ci95: tuple[float, float] | None = None
    dead_end_ci95: tuple[float, float] | None = None
    invalid_ci95: tuple[float, float] | None = None
    interval: str | None = None
    nodes_per_success: float | None = None
    plan_ms_median: float | None = None
    plan_ms_p90: float | None = None
    skipped: str | None = None
    per_seed: tuple[dict[str, Any], ...] = ()
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return as_jsonable(asdict(self))


def _rate(value: float | None, ci: Sequence[float] | None) -> str:
    if value is None:
        return "n/a"
    return f"{value:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci is not None else "")


def _num(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


@dataclass(frozen=True)
class BenchmarkResult:
    """The result of :func:`agents.benchmark`.

    :param rows: the :class:`Row` s, split by split (the agent's modes, then the control).
    :param meta: what was scored and how: ``agent``, ``kind`` (policy, factory or trainer), ``source`` (the
        suite or the records), ``splits``, ``num_assemblies`` per split, ``seeds``, ``config``; the command
        line adds ``command``.
    """

    rows: tuple[Row, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"meta": as_jsonable(self.meta), "rows": [r.to_dict() for r in self.rows]}

    def to_json(self, indent: int | None = 2) -> str:
        """The result as JSON (the rows with every field; oracle rows have ``"oracle": true``)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False) + "\n"

    def markdown(self) -> str:
        """The rows as a Markdown table; oracle rows say PRIVILEGED, skipped rows n/a with the reason."""
        lines = ["| split | agent | mode | success [95% CI] | dead end | invalid | nodes / success | "
                 "plan ms median / p90 | interval |",
                 "|---|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            mode = f"{r.mode} (oracle: privileged)" if r.oracle else r.mode
            if r.skipped is not None:
                lines.append(f"| {r.split} | {r.agent} | {mode} | n/a: {r.skipped} | n/a | n/a | n/a | n/a | |")
                continue
            lines.append(
                f"| {r.split} | {r.agent} | {mode} | {_rate(r.success_rate, r.success_ci95)} | "
                f"{_rate(r.dead_end_rate, r.dead_end_ci95)} | {_rate(r.invalid_rate, r.invalid_ci95)} | "
                f"{_num(r.nodes_per_success)} | {_num(r.plan_ms_median)} / {_num(r.plan_ms_p90)} | "
                f"{r.interval or ''} |")
        return "\n".join(lines) + "\n"
