"""The policy protocol and baseline policies.

Any object with ``act(obs, info) -> int`` is a policy (optionally ``reset(seed=None)``, called at the start
of every episode)::

    class FirstFree:
        def act(self, obs, info):
            return int(np.flatnonzero(info["action_mask"])[0])

    agents.evaluate(FirstFree(), gym.make("AssemblySeq-v0"), episodes=100)   # agents/evaluation.py

:class:`RandomPolicy` picks uniformly among the unplaced parts (it knows nothing about validity),
:class:`MaskedRandomPolicy` uniformly among the valid actions of ``info["action_mask"]``,
:class:`experts.ExpertPolicy` follows the exact expert and :class:`agents.BCPolicy` the trained network
(it reads the part poses from ``info["assembly"]``, which ``AssemblySeq-v0`` provides).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Policy", "RandomPolicy", "MaskedRandomPolicy"]


@runtime_checkable
class Policy(Protocol):
    """Chooses the next part to place: ``act(obs, info) -> int``. A ``reset(seed=None)`` method is optional."""

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> int: ...


class RandomPolicy:
    """Uniform over the real, not yet placed parts of the observation (ignores validity).

    :param seed: seed of the policy's numpy Generator.
    """

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs, info=None) -> int:
        pm = np.asarray(obs["part_mask"]).astype(bool)
        free = pm & (np.asarray(obs["part_features"])[:, 0] < 0.5)
        idx = np.flatnonzero(free) if free.any() else np.flatnonzero(pm)
        return int(self.rng.choice(idx)) if idx.size else 0


class MaskedRandomPolicy:
    """Uniform over the valid actions ``info["action_mask"]`` (action 0 when none is valid).

    :param seed: seed of the policy's numpy Generator.
    """

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs, info) -> int:
        idx = np.flatnonzero(np.asarray(info["action_mask"]))
        return int(self.rng.choice(idx)) if idx.size else 0
