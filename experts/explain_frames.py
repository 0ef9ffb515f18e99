"""Why a ``frames3d`` assembly is infeasible when every part can be reached and some part can go first: the
kind decided by re-solving the same facts under relaxations, with the culprit parts
(used by :func:`experts.explain.explain_infeasible`).

In this order, on the assembly's :class:`~asp_gym.core3d.FramesValidityTable` with hold budget ``b``:

1. ``unstable``: the finished frame does not stand by itself (some cluster of the full state is held: no
   budget helps); culprits: the parts of the held clusters of the full state;
2. ``unstable`` (``b == 0``) or ``over_hold_budget`` (``b > 0``): the same facts with a larger budget are
   feasible (with the holders as they are, or failing that with the holders transparent too); the smallest
   such budget is reported;
3. ``holder_blocks``: the same facts with every holder transparent (``holder_blocked`` all zero) and budget
   ``b`` are feasible;
4. ``ordering_conflict`` otherwise (the pairwise blockers and supports alone leave no order).

For kinds 2 and 3 the culprits are read off the lexicographically first complete order of the relaxed facts:
at every step of it that the real table rejects, the table's own reason
(:meth:`~asp_gym.core3d.FramesValidityTable.reason`) names the culprits (the parts of the held clusters past
the budget, or the held parts whose holders are in the way); their union is the kind's culprits. A relaxation
changes only the budget or the holders, so the rejected steps carry exactly the relaxed reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from asp_gym.core import FailureReason, parts_from_state
from experts.search import solve_table

__all__ = ["FramesDiagnosis", "diagnose_frames", "transparent_holders", "frames_clause", "diagnosis_phrase"]


@dataclass(frozen=True)
class FramesDiagnosis:
    """What the relaxations say about an infeasible frames3d table.

    :param kind: ``"unstable"``, ``"over_hold_budget"``, ``"holder_blocks"`` or ``"ordering_conflict"``.
    :param culprits: the culprit parts (sorted).
    :param relaxed_order: the first complete order of the relaxed facts (empty for kinds without one).
    :param steps: ``(part, reason, culprits)`` for every step of ``relaxed_order`` the real table rejects.
    :param needed_hold_budget: the smallest budget that makes the facts feasible (budget kinds), else None.
    :param holders_transparent: the relaxation that worked makes the holders transparent.
    """

    kind: str
    culprits: tuple[int, ...] = ()
    relaxed_order: tuple[int, ...] = ()
    steps: tuple[tuple[int, FailureReason, tuple[int, ...]], ...] = ()
    needed_hold_budget: int | None = None
    holders_transparent: bool = False


def transparent_holders(table: Any) -> Any:
    """The same facts with every holder transparent (no variant is ever blocked by a holder)."""
    from asp_gym.core3d import FramesValidityTable

    return FramesValidityTable(np.array(table.reachable), np.array(table.blocked_by),
                               np.zeros_like(table.holder_blocked), np.array(table.neighbours),
                               np.array(table.grounded), table.stability, table.hold_budget, table.variant_names)


def _smallest_budget(table: Any) -> Any:
    """The first feasible solution of ``table`` with a budget above its own, and that budget (None, None)."""
    n = table.num_parts
    if not solve_table(table.with_hold_budget(n)).feasible:  # n clusters at most: no budget helps
        return None, None
    for b in range(table.hold_budget + 1, n + 1):
        sol = solve_table(table.with_hold_budget(b))
        if sol.feasible:
            return sol, b
    raise AssertionError("unreachable: budget n is feasible")  # pragma: no cover


def _rejected_steps(table: Any, order: tuple[int, ...]) -> tuple[tuple[int, FailureReason, tuple[int, ...]], ...]:
    out, state = [], 0
    for a in order:
        reason, culprits = table.reason(state, a)
        if reason is not None:
            out.append((int(a), reason, tuple(int(c) for c in culprits)))
        state |= 1 << a
    return tuple(out)


def _from_relaxed(kind: str, table: Any, sol: Any, budget: int | None, transparent: bool) -> FramesDiagnosis:
    order = sol.sequence(0)
    steps = _rejected_steps(table, order)
    culprits = tuple(sorted({c for _, _, cs in steps for c in cs}))
    return FramesDiagnosis(kind, culprits, order, steps, budget, transparent)


def diagnose_frames(table: Any) -> FramesDiagnosis:
    """The kind and culprits of an infeasible frames3d table whose parts are all reachable and of which some
    part can go first (see the module docstring)."""
    held_at_end = table.stability.held_parts(table.full_state)
    if held_at_end:
        return FramesDiagnosis("unstable", parts_from_state(held_at_end))
    hold_kind = "unstable" if table.hold_budget == 0 else "over_hold_budget"
    sol, budget = _smallest_budget(table)
    if sol is not None:
        return _from_relaxed(hold_kind, table, sol, budget, False)
    clear = transparent_holders(table)
    sol = solve_table(clear)
    if sol.feasible:
        return _from_relaxed("holder_blocks", table, sol, None, True)
    sol, budget = _smallest_budget(clear)
    if sol is not None:
        return _from_relaxed(hold_kind, table, sol, budget, True)
    return FramesDiagnosis("ordering_conflict")


def _phrase(parts: tuple[int, ...]) -> str:
    p = [str(i) for i in parts]
    if len(p) == 1:
        return f"part {p[0]}"
    return f"parts {', '.join(p[:-1])} and {p[-1]}"


def frames_clause(part: int, reason: FailureReason, culprits: tuple[int, ...], first: bool, hold_budget: int,
                  last: bool) -> str | None:
    """The one-clause text of a left-over part's frames3d reason (None: a reason both levels phrase alike)."""
    if reason == FailureReason.UNSUPPORTED:
        return (f"part {part}: cannot be placed first (it does not stand on the table)" if first
                else f"part {part}: neither stands on the table nor touches a placed part")
    if reason == FailureReason.HOLDER_BLOCKS:
        return f"part {part}: the holder of {_phrase(culprits)} is in the way of every free grasp"
    if reason == FailureReason.OVER_HOLD_BUDGET:
        return (f"part {part}: placing it leaves {_phrase(culprits)} to be held, more clusters than the hold "
                f"budget of {hold_budget}")
    if reason == FailureReason.UNSTABLE:
        if last:
            return f"part {part}: the finished frame would not stand ({_phrase(culprits)} would stay held)"
        return f"part {part}: placing it leaves {_phrase(culprits)} without support (hold budget 0)"
    return None


def diagnosis_phrase(d: FramesDiagnosis, hold_budget: int) -> str:
    """The kind's phrase in the explanation's one-line text."""
    if d.kind == "ordering_conflict":
        return "ordering conflict"
    if not d.relaxed_order:
        return f"unstable: the finished frame does not stand by itself ({_phrase(d.culprits)} would stay held)"
    clear = " and transparent holders" if d.holders_transparent and d.needed_hold_budget is not None else ""
    if d.kind == "holder_blocks":
        return f"holder blocks: a holder is in the way in every order ({_phrase(d.culprits)} held; " \
               "feasible with transparent holders)"
    what = "needs a part held" if d.kind == "unstable" else f"needs more than {hold_budget} held at once"
    return (f"{d.kind.replace('_', ' ')}: every order {what} ({_phrase(d.culprits)}; feasible with hold budget "
            f"{d.needed_hold_budget}{clear})")
