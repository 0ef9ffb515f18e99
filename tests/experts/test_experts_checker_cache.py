"""The per-process checker cache behind experts.solve (experts/checker_cache.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asp_gym.errors import InvalidRobotError
from asp_gym.generator import AssemblyGenerator
from asp_gym.sim.checker import PlacementChecker
from asp_gym.sim.robot import get_robot
from experts import solve
from experts.checker_cache import CHECKERS, CheckerCache


@pytest.fixture
def cache():
    c = CheckerCache()
    yield c
    c.clear()


def test_one_checker_per_robot_spec(cache):
    default = cache.get()
    assert cache.get("iiwa7") is default and cache.get(get_robot("iiwa7")) is default
    assert cache.get(dataclasses.replace(get_robot("iiwa7"))) is default  # an equal spec shares it
    offset = cache.get("iiwa7_offset")
    assert offset is not default and offset.robot == get_robot("iiwa7_offset") and len(cache) == 2


def test_clear_drops_the_checkers(cache):
    first = cache.get()
    cache.clear()
    assert len(cache) == 0
    assert cache.get() is not first


def test_an_unknown_robot_is_refused_and_not_cached(cache):
    with pytest.raises(InvalidRobotError, match="unknown robot 'ur5'"):
        cache.get("ur5")
    assert len(cache) == 0


def test_solve_reuses_the_process_checker_and_labels_like_a_fresh_one():
    CHECKERS.clear()
    gen = AssemblyGenerator(min_parts=3, max_parts=6)
    rng = np.random.default_rng(5)
    assemblies = [gen.sample(rng) for _ in range(6)]
    try:
        cached = [solve(a) for a in assemblies]
        assert len(CHECKERS) == 1 and CHECKERS.get() is CHECKERS.get("iiwa7")
        fresh = [solve(a, checker=PlacementChecker()) for a in assemblies]
        assert [(s.feasible, s.num_sequences) for s in cached] == [(s.feasible, s.num_sequences) for s in fresh]
        assert all(c.table == f.table for c, f in zip(cached, fresh, strict=True))
        solve(assemblies[0], robot="iiwa7_offset")
        assert len(CHECKERS) == 2
    finally:
        CHECKERS.clear()
