"""The exact expert as a policy acting in ``AssemblySeq-v0`` or ``AssemblySeq3D-v0``."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from asp_gym.assembly import Assembly
from asp_gym.assembly3d import Assembly3D
from asp_gym.core import parts_from_state
from experts.search import Solution, _uniform_int, solve_table

__all__ = ["ExpertPolicy", "EXPERT_MODES"]

EXPERT_MODES = ("uniform", "first", "sequence")


class ExpertPolicy:
    """Acts in an ``AssemblySeq-v0`` or ``AssemblySeq3D-v0`` env by choosing among the expert actions of the
    current state.

    The policy reads the env's current assembly, state and validity table (``env.unwrapped.assembly``,
    ``.state``, ``.table``: a :class:`~asp_gym.core.ValidityTable` or, on the 3D level, a
    :class:`~asp_gym.core3d.FramesValidityTable` with the env's hold budget) and caches one
    :class:`~experts.search.Solution` per assembly (re-solved when the env's table differs, e.g. another hold
    budget). When no expert
    action exists (an infeasible assembly, or a state that can no longer complete) it picks a valid
    action from ``info["action_mask"]`` if there is one, else action 0.

    :param env: the (possibly wrapped) env.
    :param mode: ``"uniform"``: uniformly among the expert actions of each state (default);
        ``"first"``: the lowest-index expert action (deterministic; the first sequence in
        lexicographic order); ``"sequence"``: each expert action with probability proportional to its
        number of complete continuations, which makes whole episodes uniform over all complete orders.
    :param seed: seed of the policy's own numpy Generator (None: fresh entropy).
    :param cache_size: number of assemblies whose solutions are kept.
    """

    def __init__(self, env, mode: str = "uniform", seed: int | None = None, cache_size: int = 1024) -> None:
        if mode not in EXPERT_MODES:
            raise ValueError(f"mode={mode!r} must be one of {EXPERT_MODES}")
        self.env = env
        self.mode = mode
        self.rng = np.random.default_rng(seed)
        self._cache: OrderedDict[Assembly | Assembly3D, Solution] = OrderedDict()
        self._cache_size = int(cache_size)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; with ``seed``, also reseed the policy's Generator."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def solution(self) -> Solution:
        """The solution of the env's current assembly (cached)."""
        env = self.env.unwrapped
        assembly, table = env.assembly, env.table
        if assembly is None or table is None:
            raise RuntimeError("ExpertPolicy: the env has no assembly loaded; call env.reset() first")
        sol = self._cache.get(assembly)
        if sol is not None and (sol.table is table or sol.table == table):
            self._cache.move_to_end(assembly)
            return sol
        sol = solve_table(table)
        self._cache[assembly] = sol
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return sol

    def act(self, obs: Any, info: dict[str, Any]) -> int:
        """The next part to place (``obs`` is unused; the env's state is read directly)."""
        sol = self.solution()
        state = int(self.env.unwrapped.state)
        choices = parts_from_state(sol.expert_action_mask(state))
        if choices:
            if self.mode == "first" or len(choices) == 1:
                return int(choices[0])
            if self.mode == "uniform":
                return int(choices[int(self.rng.integers(len(choices)))])
            r = _uniform_int(self.rng, sol.count(state))  # exact, even for counts beyond float precision
            for a in choices:
                c = sol.count(state | (1 << a))
                if r < c:
                    return int(a)
                r -= c
        mask = info.get("action_mask") if info else None
        valid = np.flatnonzero(np.asarray(mask)) if mask is not None else np.empty(0, dtype=np.int64)
        if valid.size == 0:
            return 0
        if self.mode == "first":
            return int(valid[0])
        return int(valid[int(self.rng.integers(valid.size))])

    __call__ = act
