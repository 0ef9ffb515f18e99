"""The two levels as the expert sees them: which generator draws an assembly and which MuJoCo checker computes its
validity table. The one place in :mod:`experts` that names the level-specific classes; everything else dispatches
through it on ``assembly.level`` or :attr:`GenerationConfig.level <experts.generation_config.GenerationConfig.level>`.

* ``"flat"``: :class:`~asp_gym.generator.AssemblyGenerator` and :class:`~asp_gym.sim.checker.PlacementChecker`
  (a :class:`~asp_gym.core.ValidityTable`);
* ``"frames3d"``: :class:`~asp_gym.generator3d.FrameGenerator` and :class:`~asp_gym.sim.checker3d.FramesChecker`
  (a :class:`~asp_gym.core3d.FramesValidityTable` with a hold budget).

MuJoCo loads on the first checker built, not on import.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["LEVELS", "level_of", "new_checker", "table_of", "generator_class", "new_generator", "draw"]

LEVELS = ("flat", "frames3d")
"""The levels a dataset can hold: ``"flat"`` (``AssemblySeq-v0``, :class:`~asp_gym.generator.AssemblyGenerator`,
:class:`~asp_gym.sim.checker.PlacementChecker`) and ``"frames3d"`` (``AssemblySeq3D-v0``,
:class:`~asp_gym.generator3d.FrameGenerator`, :class:`~asp_gym.sim.checker3d.FramesChecker`)."""


def level_of(assembly: Any) -> str:
    """The level of an assembly (its ``level`` attribute, ``"flat"`` or ``"frames3d"``).

    :raises ValueError: for an object that is not an assembly of a known level.
    """
    level = getattr(assembly, "level", None)
    if level not in LEVELS:
        raise ValueError(f"expected an asp_gym Assembly or Assembly3D, got {type(assembly).__name__} "
                         f"(level {level!r}); build one with asp_gym.assembly_from_dict or a generator")
    return level


def new_checker(level: str, robot: Any = None) -> Any:
    """A fresh, default-configured checker of the level for ``robot`` (a spec or registered name)."""
    if level == "frames3d":
        from asp_gym.sim.checker3d import FramesChecker

        return FramesChecker(robot)
    from asp_gym.sim.checker import PlacementChecker

    return PlacementChecker(robot)


def table_of(checker: Any, assembly: Any, hold_budget: int = 1) -> Any:
    """The validity table of ``assembly`` from a checker of its level (``hold_budget``: frames3d only)."""
    if level_of(assembly) == "frames3d":
        return checker.table(assembly, hold_budget=hold_budget)
    return checker.table(assembly)


def generator_class(level: str) -> type:
    """The generator of a level: AssemblyGenerator (flat) or FrameGenerator (frames3d)."""
    if level == "frames3d":
        from asp_gym.generator3d import FrameGenerator

        return FrameGenerator
    from asp_gym.generator import AssemblyGenerator

    return AssemblyGenerator


def new_generator(level: str, params: dict[str, Any], robot: Any) -> Any:
    """The level's generator from its manifest parameters (the flat generator also takes the robot)."""
    cls = generator_class(level)
    return cls(**params) if level == "frames3d" else cls(**params, robot=robot)


def draw(generator: Any, level: str, num_parts: int, rng: np.random.Generator) -> tuple[Any, str | None]:
    """One assembly of ``num_parts`` parts and its construction kind (None on the flat level)."""
    if level == "frames3d":
        return generator.generate_with_kind(num_parts, rng)
    return generator.generate(num_parts, rng), None
