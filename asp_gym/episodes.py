"""Episode sources of ``AssemblySeq-v0``: pools of assemblies with their validity tables.

An episode needs an assembly and its :class:`~asp_gym.core.ValidityTable`. Building the table runs MuJoCo
(IK and collision checks, ~6 ms for 7 parts), so an env that builds one at every reset is limited to about
a thousand steps per second. Expert datasets already store the table of every assembly; this module lets
the env use them:

* :class:`AssemblyWithTable` is what an episode item may be besides a bare
  :class:`~asp_gym.assembly.Assembly`: any object exposing ``.assembly`` and ``.table`` (a record of
  ``experts.load_dataset(...)`` is one, and so is :class:`PooledAssembly`). ``asp_gym`` imports nothing
  from ``experts``: the protocol is all it needs;
* :class:`EpisodePool` is a fixed sequence of such items, resolved lazily (a dataset record parses its
  assembly and table on first use), checked against the env's size limit, and drawn uniformly;
* :func:`build_pool` generates assemblies and builds their tables up front, in ``spawn`` worker
  processes, for an env that should not call MuJoCo at reset.

Train/test splits are made on the item sequence (``Dataset.split`` of ``experts``, or any slicing), so
that an env for training and one for evaluation draw from disjoint assemblies::

    train, test = experts.load_dataset("runs/data/default20k").split((0.9, 0.1), seed=0)
    env = gym.make("AssemblySeq-v0", assemblies=train)        # tables from the dataset, no MuJoCo
    eval_env = gym.make("AssemblySeq-v0", assemblies=test)
"""

from __future__ import annotations

import inspect
import multiprocessing
import os
import sys
import warnings
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.assembly3d import Assembly3D
from asp_gym.core import ValidityTable
from asp_gym.core3d import FramesValidityTable
from asp_gym.errors import InputFileError

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = [
    "AssemblyWithTable",
    "EpisodeItem",
    "PooledAssembly",
    "EpisodePool",
    "build_pool",
    "is_item_with_table",
    "resolve_item",
    "assembly_from_path",
    "episode_robot",
]


class AssemblyWithTable(Protocol):
    """An assembly with its validity table for the env's robot (e.g. a record of an expert dataset)."""

    @property
    def assembly(self) -> Assembly: ...

    @property
    def table(self) -> ValidityTable: ...


EpisodeItem = Assembly | Assembly3D | AssemblyWithTable
"""One episode's assembly: bare (the env builds its table with MuJoCo) or with its table."""

_LEVEL_TYPES = {"flat": (Assembly, ValidityTable, "Assembly", "asp_gym.ValidityTable"),
                "frames3d": (Assembly3D, FramesValidityTable, "Assembly3D", "asp_gym.core3d.FramesValidityTable")}
"""Per level (``assembly.level``): the assembly class, the table class and their names in messages."""


@dataclass(frozen=True, eq=False)
class PooledAssembly:
    """An assembly and its validity table (what :func:`build_pool` returns).

    :param assembly: the assembly.
    :param table: its validity table for the robot it was built with.
    """

    assembly: Assembly
    table: ValidityTable

    def __post_init__(self) -> None:
        if self.table.num_parts != self.assembly.num_parts:
            raise ValueError(f"PooledAssembly: the table has {self.table.num_parts} parts, the assembly "
                             f"{self.assembly.num_parts}")

    @property
    def num_parts(self) -> int:
        return self.assembly.num_parts


_CLASS_ITEMS: dict[type, bool] = {}
T = TypeVar("T")


def is_item_with_table(item: Any) -> bool:
    """Whether ``item`` exposes ``.assembly`` and ``.table`` (checked without evaluating them, so a lazy
    dataset record is not parsed; the answer is kept per class when the class itself defines both)."""
    cls = type(item)
    known = _CLASS_ITEMS.get(cls)
    if known is not None:
        return known
    missing = object()
    if all(inspect.getattr_static(cls, name, missing) is not missing for name in ("assembly", "table")):
        _CLASS_ITEMS[cls] = True  # properties or slots: every instance has them
        return True
    return all(inspect.getattr_static(item, name, missing) is not missing for name in ("assembly", "table"))


class EpisodePool:
    """A fixed sequence of episode items (:data:`EpisodeItem`), resolved on first use.

    Item ``i``'s assembly and table are read (and checked) the first time it is drawn and kept; items that
    are bare assemblies have no table here (the env builds one and keeps it in :meth:`derived`). Envs given
    the same pool as ``assemblies=`` (``env.unwrapped.episode_pool``) share all of it: what one env has
    resolved, built or derived (its observation's state-independent arrays, a bare assembly's table), the others
    reuse, so a vector env of ``n`` envs parses and builds once per item, not ``n`` times. Pickling keeps the
    items (and the recorded robot) only.

    :param items: the assemblies, or objects with ``.assembly`` and ``.table``.
    :param max_parts: the env's largest assembly; larger items raise :class:`ValueError` when they are
        resolved (at once for items that report ``num_parts`` without parsing, like dataset records).
    :param where: the argument name used in error messages.
    :param level: the env's level (``"flat"``: :class:`~asp_gym.assembly.Assembly` and
        :class:`~asp_gym.core.ValidityTable`; ``"frames3d"``: :class:`~asp_gym.assembly3d.Assembly3D` and
        :class:`~asp_gym.core3d.FramesValidityTable`).
    :param robot: the robot the items' tables were built for (default: ``items.robot`` when the sequence records
        one, as an ``experts`` dataset does; else None).
    :raises ValueError: for an empty sequence or an item that is too large.
    :raises TypeError: for an item that is neither an assembly of the level nor exposes ``.assembly`` /
        ``.table``.
    """

    def __init__(self, items: Sequence[EpisodeItem], max_parts: int, where: str = "assemblies",
                 level: str = "flat", robot: RobotSpec | None = None) -> None:
        self.robot = robot if robot is not None else getattr(items, "robot", None)
        self.items: tuple = tuple(items)
        self.max_parts = int(max_parts)
        self.where = where
        self.level = level
        assembly_type, _, assembly_name, _ = _LEVEL_TYPES[level]
        if not self.items:
            raise ValueError(f"{where}: the episode source is an empty sequence; pass at least one assembly")
        for i, item in enumerate(self.items):
            if isinstance(item, assembly_type):
                self._check_size(item.num_parts, i)
            elif is_item_with_table(item):
                n = getattr(item, "num_parts", None)  # records know their size without parsing
                if isinstance(n, int):
                    self._check_size(n, i)
            else:
                raise TypeError(f"{where}[{i}]: expected an {assembly_name} or an object with .assembly and .table "
                                f"(e.g. a dataset record), got {type(item).__name__}{_level_hint(item, level)}")
        self._assembly: list[Assembly | None] = [None] * len(self.items)
        self._table: list[ValidityTable | None] = [None] * len(self.items)
        self._resolved = bytearray(len(self.items))
        self._derived: dict[Hashable, list] = {}

    def __len__(self) -> int:
        return len(self.items)

    def __getstate__(self):
        st = {"items": self.items, "max_parts": self.max_parts, "where": self.where}
        if self.level != "flat":  # a flat pool pickles as before
            st["level"] = self.level
        if self.robot is not None:
            st["robot"] = self.robot
        return st

    def __setstate__(self, st):
        self.__init__(st["items"], st["max_parts"], st["where"], st.get("level", "flat"), st.get("robot"))

    def for_env(self, level: str, max_parts: int) -> EpisodePool:
        """This pool for an env of ``level`` and ``max_parts``: itself (its caches shared) when its items were
        checked for at most ``max_parts`` parts, else its items in a new pool checked for ``max_parts``.

        :raises ValueError: when the pool is of another level."""
        if self.level != level:
            raise ValueError(f"assemblies: an EpisodePool of the {self.level!r} level, but this env is of the "
                             f"{level!r} level; pass the pool of an env of this level, or the assemblies")
        if self.max_parts <= max_parts:
            return self
        return EpisodePool(self.items, max_parts, self.where, level, self.robot)

    @property
    def num_resolved(self) -> int:
        """How many items have been drawn (resolved) so far."""
        return sum(self._resolved)

    def derived(self, key: Hashable, i: int, build: Callable[[], T]) -> T:
        """A value derived from item ``i``, built by ``build()`` the first time ``(key, i)`` is asked for and
        kept for every env sharing this pool. ``key`` names what is derived and everything it depends on (e.g.
        an env's frozen observation layout); the value must not be changed by its users."""
        slot = self._derived.get(key)
        if slot is None:
            slot = self._derived[key] = [None] * len(self.items)
        value = slot[i]
        if value is None:
            value = slot[i] = build()
        return value

    def _check_size(self, n: int, i: int) -> None:
        if n > self.max_parts:
            raise ValueError(f"{self.where}[{i}]: the assembly has {n} parts, more than this env's max_parts="
                             f"{self.max_parts}; make the env with max_parts={n} (or more) or leave such "
                             "assemblies out")

    def draw(self, rng: np.random.Generator) -> int:
        """A uniformly drawn item index."""
        return int(rng.integers(len(self.items)))

    def get(self, i: int) -> tuple[Assembly, ValidityTable | None]:
        """``(assembly, table or None)`` of item ``i`` (resolved and checked on first use)."""
        if self._resolved[i]:
            return self._assembly[i], self._table[i]
        assembly, table = resolve_item(self.items[i], f"{self.where}[{i}]", self.level)
        self._check_size(assembly.num_parts, i)
        self._assembly[i], self._table[i] = assembly, table
        self._resolved[i] = 1
        return assembly, table


def resolve_item(item: Any, where: str, level: str = "flat") -> tuple[Assembly, ValidityTable | None]:
    """``(assembly, table or None)`` of an :data:`EpisodeItem` of ``level`` (see :class:`EpisodePool`), checked.

    :raises TypeError: when ``item`` is not an episode item, or its ``.assembly`` / ``.table`` have the
        wrong types.
    :raises ValueError: when the table does not fit the assembly.
    """
    assembly_type, table_type, assembly_name, table_name = _LEVEL_TYPES[level]
    if isinstance(item, assembly_type):
        return item, None
    if not is_item_with_table(item):
        raise TypeError(f"{where}: expected an {assembly_name} or an object with .assembly and .table, got "
                        f"{type(item).__name__}{_level_hint(item, level)}")
    assembly, table = item.assembly, item.table
    if not isinstance(assembly, assembly_type):
        raise TypeError(f"{where}.assembly: expected an {assembly_name}, got {type(assembly).__name__}"
                        f"{_level_hint(assembly, level)}")
    if not isinstance(table, table_type):
        raise TypeError(f"{where}.table: expected an {table_name}, got {type(table).__name__}")
    if table.num_parts != assembly.num_parts:
        raise ValueError(f"{where}: its validity table is for a {table.num_parts}-part assembly but the assembly "
                         f"has {assembly.num_parts} parts; pass the table built for this assembly (a dataset "
                         "record carries both) or the bare Assembly (the env builds its table)")
    return assembly, table


def _level_hint(item: Any, level: str) -> str:
    """A hint for an assembly of the other level (empty for the flat level: its messages stay as they were)."""
    if level == "frames3d" and isinstance(item, Assembly):
        return " (a flat assembly: convert it with asp_gym.Assembly3D.from_flat, or use AssemblySeq-v0)"
    return ""


def assembly_from_path(path: str | os.PathLike, assembly_class: type = Assembly) -> Assembly:
    """The assembly of an ``assemblies=`` path: an assembly JSON file (a dataset directory is refused)."""
    p, text = Path(path), os.fspath(path)
    if p.is_dir() and (p / "manifest.json").is_file():
        raise InputFileError(f"assemblies={text!r}: a dataset directory, which the env does not read (asp_gym "
                             f"does not load datasets): pass assemblies=experts.load_dataset({text!r}), whose "
                             "records carry their validity tables")
    if p.is_dir():
        raise InputFileError(f"assemblies={text!r}: a directory, not an assembly JSON file (nor an expert "
                             "dataset: no manifest.json)")
    return assembly_class.from_file(p)  # missing, unreadable or invalid: one line naming the file


def episode_robot(assemblies: Any, robot: RobotSpec | str | None) -> RobotSpec:
    """The env's robot: ``robot``, else the robot an episode source records (an expert dataset's
    ``.robot``), else the default; a ``robot`` that differs from the recorded one raises ValueError."""
    from asp_gym.sim.robot import RobotSpec, get_robot

    recorded = None if assemblies is None or callable(assemblies) else getattr(assemblies, "robot", None)
    if not isinstance(recorded, RobotSpec):
        return get_robot(robot)
    if robot is None:
        return recorded
    spec = get_robot(robot)
    if (spec.name, tuple(spec.base_pos_m), float(spec.base_yaw_deg)) != (
            recorded.name, tuple(recorded.base_pos_m), float(recorded.base_yaw_deg)):
        raise ValueError(f"robot={spec.name!r}: the assemblies' validity tables were built for robot "
                         f"{recorded.name!r} (base at {tuple(recorded.base_pos_m)} m, yaw {recorded.base_yaw_deg} "
                         f"deg); leave robot unset or use a dataset generated with --robot {spec.name}")
    return spec


# ---------------------------------------------------------------------------------------- pre-built pools
def _main_module_is_spawn_safe() -> bool:
    """Whether ``spawn`` workers can start: they re-import the ``__main__`` script, so a script without an
    ``if __name__ == "__main__":`` guard would make every worker run the script again."""
    main = sys.modules.get("__main__")
    file = getattr(main, "__file__", None)
    if not file or getattr(main, "__spec__", None) is not None:  # interactive, -c, -m or an entry point
        return True
    try:
        text = Path(file).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return True
    return "__name__" in text and "__main__" in text


def _tables(job: tuple[Any, list[Assembly], str, int]) -> list[ValidityTable]:
    robot, assemblies, level, hold_budget = job
    if level == "frames3d":
        from asp_gym.sim.checker3d import FramesChecker

        checker3d = FramesChecker(robot)
        return [checker3d.table(a, hold_budget=hold_budget) for a in assemblies]
    from asp_gym.sim.checker import PlacementChecker

    checker = PlacementChecker(robot)
    return [checker.table(a) for a in assemblies]


def build_pool(num_assemblies: int, *, min_parts: int = 3, max_parts: int = 7, robot=None, seed: int = 0,
               workers: int | None = None, generator=None, level: str = "flat",
               hold_budget: int = 1) -> list[PooledAssembly]:
    """Generate assemblies and build their validity tables up front (MuJoCo, in worker processes).

    The assemblies are drawn in this process from one seeded generator (the same seed gives the same
    pool, whatever the number of workers); the tables are built in ``workers`` ``spawn`` processes (MuJoCo
    state must not be forked). Inside a daemon process (e.g. a vector-env worker), or from a script
    without an ``if __name__ == "__main__":`` guard, everything runs in this process.

    :param num_assemblies: pool size.
    :param min_parts: smallest assembly of the default generator.
    :param max_parts: largest assembly of the default generator.
    :param robot: the robot the tables are for (a :class:`~asp_gym.sim.RobotSpec` or name; None: default).
    :param seed: seed of the assembly draws.
    :param workers: worker processes (None: the CPUs this process may use; 1: none).
    :param generator: an :class:`~asp_gym.generator.AssemblyGenerator` (or any object with
        ``sample(rng) -> Assembly``) instead of the default natural mix of ``min_parts``..``max_parts``.
    :param level: ``"flat"`` (:class:`~asp_gym.sim.PlacementChecker` tables; default generator
        :class:`~asp_gym.generator.AssemblyGenerator`) or ``"frames3d"``
        (:class:`~asp_gym.sim.checker3d.FramesChecker` tables; default generator
        :class:`~asp_gym.generator3d.FrameGenerator`).
    :param hold_budget: the frames3d tables' hold budget (ignored on the flat level).
    :return: one :class:`PooledAssembly` per assembly, in draw order (a natural mix of feasible and
        infeasible assemblies with the default generator).
    :raises ValueError: for a non-positive size or worker count.
    """
    from asp_gym.generator import AssemblyGenerator
    from asp_gym.sim.robot import get_robot

    if num_assemblies < 1:
        raise ValueError(f"build_pool: num_assemblies={num_assemblies} must be >= 1")
    if workers is not None and workers < 1:
        raise ValueError(f"build_pool: workers={workers} must be >= 1 (or None for every available CPU)")
    if level not in _LEVEL_TYPES:
        raise ValueError(f"build_pool: level={level!r} is not one of {sorted(_LEVEL_TYPES)}")
    spec = get_robot(robot)
    if generator is not None:
        gen = generator
    elif level == "frames3d":
        from asp_gym.generator3d import FrameGenerator

        gen = FrameGenerator(min_parts=min_parts, max_parts=max_parts)
    else:
        gen = AssemblyGenerator(min_parts=min_parts, max_parts=max_parts)
    rng = np.random.default_rng(seed)
    assemblies = [gen.sample(rng) for _ in range(int(num_assemblies))]
    n_workers = len(os.sched_getaffinity(0)) if workers is None else int(workers)
    n_workers = min(n_workers, len(assemblies))
    if n_workers > 1 and multiprocessing.current_process().daemon:
        n_workers = 1  # daemon processes may not have children
    if n_workers > 1 and not _main_module_is_spawn_safe():
        warnings.warn(f"build_pool: building the tables in this process, not in {n_workers} workers: the script "
                      f"{sys.modules['__main__'].__file__} has no 'if __name__ == \"__main__\":' guard, which "
                      "worker processes (started with 'spawn') need; add the guard to use the workers",
                      RuntimeWarning, stacklevel=2)
        n_workers = 1
    if n_workers == 1:
        tables = _tables((spec, assemblies, level, hold_budget))
    else:
        chunks = [assemblies[k::n_workers] for k in range(n_workers)]
        with multiprocessing.get_context("spawn").Pool(n_workers) as pool:
            parts = pool.map(_tables, [(spec, c, level, hold_budget) for c in chunks])
        tables = [None] * len(assemblies)
        for k, part in enumerate(parts):
            tables[k::n_workers] = part
    return [PooledAssembly(a, t) for a, t in zip(assemblies, tables, strict=True)]
