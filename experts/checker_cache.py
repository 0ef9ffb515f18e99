"""One MuJoCo placement checker per robot, level and process, reused by :func:`experts.solve`.

Building a :class:`~asp_gym.sim.checker.PlacementChecker` compiles the robot and the scene template and
starts with an empty IK cache; :func:`experts.solve` used to build one per call, which made it about three
times slower than labelling with one reused checker (78 against 235 assemblies/s on the 3-7 mix). A checker
is a deterministic function of its robot (every trajectory is fixed per part pose and grasp variant; the
caches inside it only save work), so reusing one changes no label.

The cache is keyed by the :class:`~asp_gym.sim.robot.RobotSpec` (a frozen dataclass: two equal specs share
a checker) and the level (``"flat"``: a :class:`~asp_gym.sim.checker.PlacementChecker`; ``"frames3d"``: a
:class:`~asp_gym.sim.checker3d.FramesChecker`, whose tables take the hold budget per call), and holds at most
one checker per distinct (spec, level) for the life of the process, each with its default caches. It is not thread-safe: threads that label in
parallel pass their own ``checker=`` to :func:`experts.solve`. Forked workers inherit a copy. An MJCF file
that changes on disk after its checker was built is not re-read; :meth:`CheckerCache.clear` (tests do)
drops every checker.

:func:`explained_table` is the table :func:`experts.explain_infeasible` explains, computed here when none is given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from asp_gym.sim.robot import RobotSpec, get_robot
from experts.levels import LEVELS, level_of, new_checker, table_of

if TYPE_CHECKING:  # pragma: no cover
    from asp_gym.sim.checker import PlacementChecker
    from asp_gym.sim.checker3d import FramesChecker

__all__ = ["CheckerCache", "CHECKERS", "explained_table"]


class CheckerCache:
    """Default-configured checkers, one per robot spec and level."""

    def __init__(self) -> None:
        self._checkers: dict[tuple[RobotSpec, str], PlacementChecker | FramesChecker] = {}

    def get(self, robot: RobotSpec | str | None = None, level: str = "flat") -> PlacementChecker | FramesChecker:
        """The checker of ``robot`` (a spec or registered name; None: ``"iiwa7"``) for ``level`` (``"flat"`` or
        ``"frames3d"``), built on first use.

        :raises InvalidRobotError: for an unknown robot name.
        :raises ValueError: for an unknown level.
        """
        if level not in LEVELS:
            raise ValueError(f"level={level!r}: must be one of {', '.join(map(repr, LEVELS))}")
        spec = get_robot(robot)
        checker = self._checkers.get((spec, level))
        if checker is None:
            checker = self._checkers[(spec, level)] = new_checker(level, spec)
        return checker

    def clear(self) -> None:
        """Drop every cached checker (the next :meth:`get` builds a new one)."""
        self._checkers.clear()

    def __len__(self) -> int:
        return len(self._checkers)


CHECKERS = CheckerCache()
"""The process's cache, used by :func:`experts.solve` when no ``checker`` is passed."""


def explained_table(assembly: Any, spec: Any, table: Any = None, solution: Any = None, hold_budget: int = 1) -> Any:
    """The validity table :func:`experts.explain_infeasible` explains: ``table``, else the solution's, else from
    MuJoCo (flat: a fresh PlacementChecker; frames3d: the process's FramesChecker of the robot, with
    ``hold_budget``).

    :raises ValueError: when the table's level or number of parts is not the assembly's.
    """
    level = level_of(assembly)
    if table is None:
        table = solution.table if solution is not None else None
    if table is None:
        if level == "frames3d":
            table = table_of(CHECKERS.get(spec, level), assembly, hold_budget)
        else:
            table = new_checker(level, spec).table(assembly)
    if getattr(table, "level", "flat") != level:
        raise ValueError(f"explain_infeasible: a {table.level} validity table for a {level} assembly; pass the "
                         "table of this assembly")
    if table.num_parts != assembly.num_parts:
        raise ValueError(f"explain_infeasible: the validity table has {table.num_parts} parts, the assembly "
                         f"{assembly.num_parts}; pass the table of this assembly")
    return table
