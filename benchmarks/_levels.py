"""Natural assemblies of either level with their validity tables, for the benchmarks that compare levels."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np


def natural_tables(level: str, size: int, count: int, seed: int, robot: str, hold_budget: int = 1
                   ) -> Iterator[tuple[object, object]]:
    """``count`` natural assemblies of ``size`` parts of ``level`` (``"flat"`` or ``"frames3d"``) and their
    validity tables (frames3d: with ``hold_budget``), drawn from one generator seeded by ``(seed, size, level)``;
    the generator and checker are the level's own (:mod:`experts.levels`)."""
    from experts.levels import generator_class, new_checker, table_of

    rng = np.random.default_rng([seed, size, 0 if level == "flat" else 1])
    gen = generator_class(level)(min_parts=size, max_parts=size)
    checker = new_checker(level, robot)
    for _ in range(count):
        a = gen.sample(rng)
        yield a, table_of(checker, a, hold_budget=hold_budget)
