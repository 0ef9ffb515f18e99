"""Fuzzing ``AssemblySeq-v0.step`` with actions of any type (issue 10): an integer in the action space acts
like the Python int; anything else raises TypeError or ValueError naming the action, and leaves the
episode as it was."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from fuzz_strategies import any_action, fuzz_settings
from helpers import flanked
from hypothesis import given
from hypothesis import strategies as st

import asp_gym  # noqa: F401

MAX_PARTS = 5


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=MAX_PARTS).unwrapped
    yield e
    e.close()


def _as_index(action) -> int | None:
    """The part index ``action`` stands for, or None if it is not an integer of the action space."""
    if isinstance(action, np.ndarray) and action.shape == () and np.issubdtype(action.dtype, np.integer):
        action = action[()]
    if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
        return None
    return int(action) if 0 <= int(action) < MAX_PARTS else None


@fuzz_settings(2.0)
@given(prefix=st.lists(st.integers(0, 2), max_size=2), action=any_action)
def test_any_action_is_an_integer_or_refused(env, prefix, action):
    env.reset(options={"assembly": flanked()})
    for a in prefix:  # some state along an episode (maybe already over: actions are checked then too)
        env.step(a)
    before = (env.state, list(env.placed), env._done)
    index = _as_index(action)
    try:
        got = env.step(action)
    except (TypeError, ValueError) as exc:
        assert index is None, f"refused the valid action {action!r}: {exc}"
        assert str(exc).startswith("action ") and "\n" not in str(exc)
        assert (env.state, list(env.placed), env._done) == before  # nothing changed
        return
    assert index is not None, f"accepted {action!r} ({type(action).__name__})"
    # the same as stepping with the Python int from the same state
    env.reset(options={"assembly": flanked()})
    for a in prefix:
        env.step(a)
    want = env.step(index)
    assert got[1:4] == want[1:4] and got[4]["placed"] == want[4]["placed"]
