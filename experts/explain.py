"""Why an assembly is infeasible, from the exact checker: :func:`explain_infeasible`.

The explanation is read off the validity table (:class:`asp_gym.core.ValidityTable`) and the exact
search (:class:`experts.search.Solution`); nothing here re-implements validity:

* ``feasible`` is the expert's answer (some order places every part);
* the *kind* of an infeasible assembly, checked in this order:

  1. ``"unreachable_part"``: some part has no grasp variant whose descent the arm can carry out (IK
     fails, a joint limit or the table is in the way) -- no order can place it;
  2. ``"no_valid_first_part"``: nothing can be placed in the empty state (only profiles may go first,
     and none of them is reachable);
  3. ``"ordering_conflict"``: every part can be placed in some state, but no order places them all;

* the *largest placeable set*: among the states reachable from the empty state by valid placements,
  one with the most parts placed (exact: the search visits every reachable state). Ties are broken
  by the smallest bitmask (the set whose highest-numbered parts are lowest), and the order given is
  the lexicographically smallest valid order that places exactly that set;
* for every part left over, why it cannot follow that set -- the core's
  :meth:`~asp_gym.core.ValidityTable.reason` in that state: ``"unreachable"`` (no reachable grasp),
  ``"unsupported"`` (it touches no placed part; in the empty state: it is not a profile) or
  ``"blocked"`` (each reachable grasp variant collides with some placed part; the parts listed are the
  union over the variants of their blocked-by sets intersected with the placed set).

A largest placeable set is maximal: no part can follow it, so every left-over part has one of those
reasons.

A ``frames3d`` assembly (:class:`asp_gym.assembly3d.Assembly3D`; the level is read off ``assembly.level``) is
checked by a :class:`~asp_gym.sim.checker3d.FramesChecker` with a hold budget; after the first two kinds its
kind is decided by re-solving the same facts under relaxations (a larger budget, transparent holders), which
adds the kinds ``"unstable"``, ``"over_hold_budget"`` and ``"holder_blocks"`` with their culprit parts
(:mod:`experts.explain_frames`), and its left-over parts may also carry those three reasons. The result is a frozen :class:`InfeasibilityExplanation` with a one-line :attr:`~InfeasibilityExplanation.text`, a
JSON-able :meth:`~InfeasibilityExplanation.to_dict` and a picture with the culprit parts highlighted
(:meth:`~InfeasibilityExplanation.save_png`; ``asp-gym explain FILE --out why.png``)::

    import experts
    why = experts.explain_infeasible(assembly)            # MuJoCo table for the default robot
    print(why.text)   # infeasible, ordering conflict: at most 4 of 6 parts can be placed (order 0, 2, 1, 3); ...
"""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from asp_gym.core import FailureReason, ValidityTable, parts_from_state
from experts.checker_cache import explained_table
from experts.explain_frames import FramesDiagnosis, diagnose_frames
from experts.search import Solution, solve_table

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Iterable

    import numpy as np

    from asp_gym.assembly import Assembly
    from asp_gym.assembly3d import Assembly3D
    from asp_gym.core3d import FramesValidityTable
    from asp_gym.sim.robot import RobotSpec
    from experts.records import Record

__all__ = ["InfeasibilityKind", "InfeasibilityExplanation", "LeftOverPart", "UnreachablePart",
           "explain_infeasible", "infeasibility_kinds", "HIGHLIGHT_ROLES"]


class InfeasibilityKind(enum.StrEnum):
    """The kind of an infeasible assembly (checked in this order; see the module docstring)."""

    UNREACHABLE_PART = "unreachable_part"
    NO_VALID_FIRST_PART = "no_valid_first_part"
    ORDERING_CONFLICT = "ordering_conflict"
    UNSTABLE = "unstable"  # frames3d only, as the next two (experts.explain_frames)
    OVER_HOLD_BUDGET = "over_hold_budget"
    HOLDER_BLOCKS = "holder_blocks"


HIGHLIGHT_ROLES = ("blocked", "unsupported", "unreachable", "blocker", "unstable", "over_hold_budget", "holder_blocks")
"""The roles a part can have in the picture: a left-over part by its reason, or a placed part that
blocks a left-over one (``"blocker"``: a grasp collides with it, or on frames3d its holder is in the way);
the last three are reasons of the frames3d level only."""


@dataclass(frozen=True)
class UnreachablePart:
    """A part that no grasp variant reaches.

    :param part: part index.
    :param radius_m: distance of the part's centre from the robot base axis, in the base frame [m]
        (:func:`asp_gym.geometry.part_workspace_m`).
    """

    part: int
    radius_m: float


@dataclass(frozen=True)
class LeftOverPart:
    """A part that cannot follow the largest placeable set, and why (facts of the validity table).

    :param part: part index.
    :param reason: the core's reason in the largest set's state: ``UNREACHABLE``, ``UNSUPPORTED`` or
        ``BLOCKED`` (:meth:`asp_gym.core.ValidityTable.reason`).
    :param blocking_parts: placed parts that some reachable grasp variant of this part collides with
        (the union over the variants); for ``BLOCKED`` every variant collides with at least one of them.
        Listed for any reason (an unsupported part may also be blocked).
    :param variant_blockers: per reachable grasp variant, ``(variant name, placed parts it collides
        with)``; an empty tuple of parts is a free grasp.
    :param supported: the part touches a placed part (in the empty state: it may be placed first).
    :param radius_m: distance of the part's centre from the robot base axis [m].
    :param first: the reasons are those of the empty state (nothing can be placed first).
    :param culprits: frames3d: the culprit parts of the reason (:meth:`FramesValidityTable.reason
        <asp_gym.core3d.FramesValidityTable.reason>`: held parts, or the held parts whose holder blocks).
    :param level: the level of the assembly (``"flat"`` or ``"frames3d"``).
    :param hold_budget: frames3d: the hold budget of the table.
    :param last: frames3d: the part is the last one missing (its placement would finish the frame).
    """

    part: int
    reason: FailureReason
    blocking_parts: tuple[int, ...]
    variant_blockers: tuple[tuple[str, tuple[int, ...]], ...]
    supported: bool
    radius_m: float
    first: bool = False
    culprits: tuple[int, ...] = ()
    level: str = "flat"
    hold_budget: int | None = None
    last: bool = False

    @property
    def text(self) -> str:
        """One clause, e.g. ``"part 5: every reachable grasp collides with part 3 or 4"``."""
        if self.level == "frames3d":
            from experts.explain_frames import frames_clause

            clause = frames_clause(self.part, self.reason, self.culprits, self.first, self.hold_budget, self.last)
            if clause is not None:
                return clause
        if self.reason == FailureReason.UNREACHABLE:
            return f"part {self.part}: no grasp reaches it ({self.radius_m:.3f} m from the robot base)"
        if self.reason == FailureReason.UNSUPPORTED:
            return (f"part {self.part}: cannot be placed first (only a profile can)" if self.first
                    else f"part {self.part}: touches no placed part")
        return f"part {self.part}: every reachable grasp collides with {_parts_phrase(self.blocking_parts)}"

    def to_dict(self) -> dict[str, Any]:
        out = {
            "part": self.part,
            "reason": self.reason.value,
            "blocking_parts": list(self.blocking_parts),
            "variants": [{"variant": name, "collides_with": list(b)} for name, b in self.variant_blockers],
            "supported": self.supported,
            "radius_m": round(self.radius_m, 4),
            "text": self.text,
        }
        if self.level == "frames3d":
            out["culprits"] = list(self.culprits)
        return out


@dataclass(frozen=True)
class InfeasibilityExplanation:
    """Why an assembly is (in)feasible for a robot; see the module docstring for every field's meaning.

    :param assembly: the assembly explained.
    :param robot: the robot whose validity table was used.
    :param feasible: some order places every part (the exact expert's answer).
    :param kind: None when feasible, else the :class:`InfeasibilityKind`.
    :param num_sequences: number of complete orders (0 when infeasible).
    :param unreachable: every part no grasp variant reaches, with its radius from the base.
    :param placed_order: a valid order that places the largest placeable set (for a feasible assembly:
        the lexicographically first complete order).
    :param num_largest_sets: how many different sets of that size are reachable (the one shown is the
        smallest bitmask).
    :param left_over: one entry per part outside the largest placeable set, by part index.
    :param level: ``"flat"`` or ``"frames3d"``.
    :param hold_budget: frames3d: the hold budget of the table explained (None on the flat level).
    :param diagnosis: frames3d and infeasible: what the relaxations say
        (:class:`~experts.explain_frames.FramesDiagnosis`: culprits, the relaxed order, the budget needed).
    """

    assembly: Assembly
    robot: RobotSpec
    feasible: bool
    kind: InfeasibilityKind | None
    num_sequences: int
    unreachable: tuple[UnreachablePart, ...]
    placed_order: tuple[int, ...]
    num_largest_sets: int
    left_over: tuple[LeftOverPart, ...]
    level: str = "flat"
    hold_budget: int | None = None
    diagnosis: FramesDiagnosis | None = None

    @property
    def culprits(self) -> tuple[int, ...]:
        """The culprit parts of a frames3d kind (:mod:`experts.explain_frames`; empty otherwise)."""
        return () if self.diagnosis is None else self.diagnosis.culprits

    @property
    def num_parts(self) -> int:
        return self.assembly.num_parts

    @property
    def placed(self) -> tuple[int, ...]:
        """The largest placeable set, sorted."""
        return tuple(sorted(self.placed_order))

    @property
    def placed_state(self) -> int:
        """The largest placeable set as a bitmask."""
        return sum(1 << int(a) for a in self.placed_order)

    @property
    def blockers(self) -> tuple[int, ...]:
        """Placed parts that block some left-over part's grasps (sorted)."""
        return tuple(sorted({b for lo in self.left_over for b in lo.blocking_parts}))

    def roles(self) -> dict[int, str]:
        """``{part: role}`` of the culprit parts (a role of :data:`HIGHLIGHT_ROLES`): each left-over part
        by its reason, each placed part that blocks one as ``"blocker"``."""
        out = {b: "blocker" for b in self.blockers}
        for lo in self.left_over:
            if lo.reason == FailureReason.HOLDER_BLOCKS:
                out.update({c: "blocker" for c in lo.culprits})
        for lo in self.left_over:
            out[lo.part] = lo.reason.value
        return out

    @property
    def text(self) -> str:
        """The explanation in one line."""
        n = self.num_parts
        if self.feasible:
            order = ", ".join(map(str, self.placed_order))
            many = "order" if self.num_sequences == 1 else "orders"
            return f"feasible: {self.num_sequences} complete {many} of {n} parts, e.g. {order}"
        phrase = {
            InfeasibilityKind.UNREACHABLE_PART:
                "unreachable " + ("part " if len(self.unreachable) == 1 else "parts ")
                + ", ".join(str(u.part) for u in self.unreachable),
            InfeasibilityKind.NO_VALID_FIRST_PART: "no valid first part",
            InfeasibilityKind.ORDERING_CONFLICT: "ordering conflict",
        }.get(self.kind)
        if self.diagnosis is not None:
            from experts.explain_frames import diagnosis_phrase

            phrase = diagnosis_phrase(self.diagnosis, self.hold_budget)
        k = len(self.placed_order)
        if k == 0:
            head = f"infeasible, {phrase}: none of the {n} parts can be placed"
        else:
            head = (f"infeasible, {phrase}: at most {k} of {n} parts can be placed "
                    f"(order {', '.join(map(str, self.placed_order))})")
        return "; ".join([head, *(lo.text for lo in self.left_over)])

    def __str__(self) -> str:
        return self.text

    def to_dict(self) -> dict[str, Any]:
        """The explanation as plain JSON types (the assembly in its JSON form); a frames3d one adds ``level``,
        ``hold_budget``, ``culprits`` and ``relaxation`` (the relaxed order, its rejected steps and the budget
        needed)."""
        out = {
            "feasible": self.feasible,
            "kind": None if self.kind is None else self.kind.value,
            "num_parts": self.num_parts,
            "robot": self.robot.name,
            "num_sequences": self.num_sequences,
            "unreachable_parts": [{"part": u.part, "radius_m": round(u.radius_m, 4)} for u in self.unreachable],
            "largest_placeable": {"parts": list(self.placed), "order": list(self.placed_order),
                                  "num_largest_sets": self.num_largest_sets},
            "left_over": [lo.to_dict() for lo in self.left_over],
            "text": self.text,
            "assembly": self.assembly.to_dict(),
        }
        if self.level == "frames3d":
            d = self.diagnosis
            out.update(level=self.level, hold_budget=self.hold_budget, culprits=list(self.culprits))
            out["relaxation"] = None if d is None else {
                "order": list(d.relaxed_order), "needed_hold_budget": d.needed_hold_budget,
                "holders_transparent": d.holders_transparent,
                "rejected_steps": [{"part": a, "reason": r.value, "culprits": list(c)} for a, r, c in d.steps]}
        return out

    # ------------------------------------------------------------------ picture
    def render(self, *, height: int = 480, width: int = 640) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of the scene: the largest placeable set placed, the culprit parts
        coloured by role (:data:`asp_gym.sim.highlight.HIGHLIGHT_RGBA`), the other parts as ghosts; no
        labels (see :meth:`save_png`). A frames3d scene also shows the held parts and their holders
        (:mod:`asp_gym.sim.render3d`). Needs ``MUJOCO_GL=egl``."""
        from asp_gym.sim.highlight import HIGHLIGHT_RGBA, render_highlight

        colors = {p: HIGHLIGHT_RGBA[r] for p, r in self.roles().items()}
        return render_highlight(self.assembly, self.placed_state, colors, robot=self.robot, height=height,
                                width=width)

    def save_png(self, path: str | os.PathLike, *, height: int = 480, width: int = 640) -> str:
        """Write the picture with part numbers, the one-line text as its title and a legend of the roles,
        atomically; returns the path.

        :raises asp_gym.errors.OutputPathError: (a ``ValueError``) for a path that does not end in
            ``.png``, is a directory or cannot be written (checked before rendering; a missing directory
            is created).
        """
        from asp_gym.sim.highlight import HIGHLIGHT_RGBA, check_png_path, save_highlight_png

        out = check_png_path(path)
        roles = self.roles()
        legend = {"placed (largest placeable set)": None}
        names = {"blocked": "left over: every grasp blocked", "unsupported": "left over: unsupported",
                 "unreachable": "left over: unreachable", "blocker": "placed, blocks a left-over part",
                 "unstable": "left over: leaves a part unsupported", "over_hold_budget":
                 "left over: more held than the budget", "holder_blocks": "left over: a holder is in the way"}
        for role in HIGHLIGHT_ROLES:
            if role in roles.values():
                legend[names[role]] = HIGHLIGHT_RGBA[role]
        if len(self.placed_order) < self.num_parts:
            legend["not placed"] = "ghost"
        colors = {p: HIGHLIGHT_RGBA[r] for p, r in roles.items()}
        save_highlight_png(out, self.assembly, self.placed_state, colors, robot=self.robot, title=self.text,
                           legend=legend, height=height, width=width)
        return out


def _parts_phrase(parts: tuple[int, ...]) -> str:
    """``part 3``, ``part 3 or 4``, ``part 2, 3 or 4``."""
    p = [str(i) for i in parts]
    if len(p) == 1:
        return f"part {p[0]}"
    return f"part {', '.join(p[:-1])} or {p[-1]}"


def _order_to(table: ValidityTable, target: int) -> tuple[int, ...]:
    """The lexicographically smallest valid order that places exactly the parts of ``target`` (which must
    be reachable): :meth:`ValidityTable.first_valid_order`."""
    order = table.first_valid_order(target)
    if order is None:  # pragma: no cover - the target comes from the reachable states
        raise RuntimeError(f"state {target:#x} is not reachable")
    return order


def _left_over(table: ValidityTable | FramesValidityTable, state: int, a: int, radius_m: float) -> LeftOverPart:
    reason, culprits = table.reason(state, a)
    names = table.variant_names[a] if table.variant_names is not None else None
    variants = []
    for k in range(table.reachable.shape[1]):
        if table.reachable[a, k]:
            name = names[k] if names is not None and k < len(names) else str(k)
            variants.append((name, parts_from_state(int(table.blocked_by[a, k]) & state)))
    blocking = tuple(sorted({b for _, bs in variants for b in bs}))
    if reason is None:  # pragma: no cover - a largest placeable set is maximal
        raise RuntimeError(f"part {a} can follow state {state:#x}: not a largest placeable set")
    if table.level == "frames3d":
        supported = bool(table.grounded[a]) or bool(int(table.neighbours[a]) & state)
        return LeftOverPart(part=a, reason=reason, blocking_parts=blocking, variant_blockers=tuple(variants),
                            supported=supported, radius_m=radius_m, first=state == 0,
                            culprits=tuple(int(c) for c in culprits), level="frames3d",
                            hold_budget=table.hold_budget, last=(state | 1 << a) == table.full_state)
    supported = bool(table.first_allowed[a]) if state == 0 else bool(int(table.neighbours[a]) & state)
    return LeftOverPart(part=a, reason=reason, blocking_parts=blocking, variant_blockers=tuple(variants),
                        supported=supported, radius_m=radius_m, first=state == 0)


def explain_infeasible(assembly: Assembly | Assembly3D, *, robot: RobotSpec | str | None = None,
                       table: ValidityTable | FramesValidityTable | None = None, solution: Solution | None = None,
                       hold_budget: int = 1) -> InfeasibilityExplanation:
    """Explain why ``assembly`` is infeasible for ``robot`` (or confirm that it is feasible); either level,
    read off ``assembly.level``.

    :param assembly: the assembly (flat :class:`~asp_gym.assembly.Assembly` or frames3d
        :class:`~asp_gym.assembly3d.Assembly3D`).
    :param robot: robot name or :class:`~asp_gym.sim.RobotSpec` (None: ``"iiwa7"``); used for the
        validity table when ``table`` is not given, for the parts' radii, and for the picture. It must be
        the robot ``table`` was computed for.
    :param table: the assembly's validity table (None: computed with MuJoCo for ``robot``).
    :param solution: the exact search of ``table`` if already done (None: :func:`experts.solve_table`).
    :param hold_budget: frames3d, when the table is computed here: the hold budget (a given table keeps its own).
    :returns: an :class:`InfeasibilityExplanation`.
    :raises ValueError: when ``table`` or ``solution`` does not have the assembly's number of parts or level.
    """
    from asp_gym.geometry import part_workspace_m
    from asp_gym.sim.robot import get_robot

    spec = get_robot(robot)
    n = assembly.num_parts
    table = explained_table(assembly, spec, table, solution, hold_budget)
    if solution is None:
        solution = solve_table(table)
    elif solution.num_parts != n:
        raise ValueError(f"explain_infeasible: the solution has {solution.num_parts} parts, the assembly {n}")
    radius = [float(r) for r in part_workspace_m(assembly, spec)[:, 0]]
    unreachable = tuple(UnreachablePart(a, radius[a]) for a in range(n) if not table.reachable[a].any())
    frames = {} if table.level == "flat" else {"level": table.level, "hold_budget": table.hold_budget}

    if solution.feasible:
        return InfeasibilityExplanation(assembly, spec, True, None, int(solution.num_sequences), unreachable,
                                        solution.sequence(0), 1, (), **frames)
    states = solution.reachable_states()
    size = max(s.bit_count() for s in states)
    largest = [s for s in states if s.bit_count() == size]
    target = min(largest)
    if unreachable:
        kind = InfeasibilityKind.UNREACHABLE_PART
    elif table.valid_actions(0) == 0:
        kind = InfeasibilityKind.NO_VALID_FIRST_PART
    elif frames:
        frames["diagnosis"] = diagnose_frames(table)
        kind = InfeasibilityKind(frames["diagnosis"].kind)
    else:
        kind = InfeasibilityKind.ORDERING_CONFLICT
    left = tuple(_left_over(table, target, a, radius[a]) for a in range(n) if not (target >> a) & 1)
    return InfeasibilityExplanation(assembly, spec, False, kind, 0, unreachable, _order_to(table, target),
                                    len(largest), left, **frames)


def infeasibility_kinds(records: Iterable[Record]) -> np.ndarray:
    """The kind of each record: ``"feasible"``, or the :class:`InfeasibilityKind` value of an infeasible
    one (:func:`explain_infeasible` on the record's stored validity table: exact, no MuJoCo).

    :param records: dataset records (:class:`experts.Record`).
    :returns: a string array with one entry per record, in their order.
    """
    import numpy as np

    return np.array(["feasible" if r.feasible else explain_infeasible(r.assembly, table=r.table).kind.value
                     for r in records])
