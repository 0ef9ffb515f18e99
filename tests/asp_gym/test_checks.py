"""asp_gym.checks: the field checks every configuration dataclass uses (nothing coerced, NaN refused)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
from asp_gym.checks import check_bool, check_choice, check_float, check_int


@pytest.mark.parametrize("value", [True, 1.5, 2.0, "3", None, math.nan, [1]])
def test_check_int_refuses_what_is_not_an_integer(value):
    with pytest.raises(ValueError, match=r"^C.f=.*: must be an integer in \[1, 5\]$"):
        check_int("C.f", value, lo=1, hi=5)


def test_check_int_accepts_integers_in_range_and_none_when_optional():
    for v in (1, 5, np.int64(3)):
        check_int("C.f", v, lo=1, hi=5)
    check_int("C.f", None, lo=1, optional=True)
    with pytest.raises(ValueError, match=r"C.f=6: must be an integer in \[1, 5\] \(or None\); fix it"):
        check_int("C.f", 6, lo=1, hi=5, optional=True, hint="fix it")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, "0.5", None, 0.0, 1.0])
def test_check_float_refuses_non_finite_non_numbers_and_open_bounds(value):
    with pytest.raises(ValueError, match=r"C.x=.*: must be a finite number in \(0, 1\)"):
        check_float("C.x", value, lo=0.0, hi=1.0, lo_open=True, hi_open=True)


def test_check_float_accepts_ints_and_numpy_floats():
    check_float("C.x", 1, lo=0.0)
    check_float("C.x", np.float32(0.5), lo=0.0, hi=1.0)


def test_check_bool_and_choice():
    check_bool("C.b", np.bool_(True))
    with pytest.raises(ValueError, match="C.b=1: must be True or False"):
        check_bool("C.b", 1)
    with pytest.raises(ValueError, match=r"C.c=\['a'\]: is not one of \('a', 'b'\)"):
        check_choice("C.c", ["a"], ("a", "b"))


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(max_parts=7.5), r"AssemblySeqEnv.max_parts=7.5: must be an integer in \[1, 24\]"),
    (dict(max_parts=True), r"AssemblySeqEnv.max_parts=True"),
    (dict(min_parts=2.5), r"AssemblySeqEnv.min_parts=2.5: must be an integer in \[1, 7\]"),
    (dict(reward_failure=math.nan), r"AssemblySeqEnv.reward_failure=nan: must be a finite number"),
    (dict(pool_size=1.5), r"AssemblySeqEnv.pool_size=1.5: must be an integer >= 0"),
])
def test_env_refuses_coerced_arguments(kwargs, match):
    # before: max_parts=7.5 made a 7-slot env, True a 1-slot one, and a NaN reward was kept
    with pytest.raises(ValueError, match=match):
        gym.make("AssemblySeq-v0", **kwargs)
