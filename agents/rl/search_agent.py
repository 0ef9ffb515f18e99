"""Acting with search: a policy's per-part probabilities order the planner's depth-first search.

:class:`SearchAgent` wraps any policy that gives per-part probabilities in other states than the current
one (a :class:`~agents.BCPolicy`: its network's probabilities; an :class:`~agents.rl.RLPolicy`: its action
distribution or Q-values) and acts by planning at the start of each episode with
:func:`agents.search.search_sequences`: from the empty state it expands the parts a validity model allows,
deepest state first and in the order of the policy's probabilities, and keeps the complete sequence with
the best score (the smallest step probability along it). The policy only orders the search; which
placements are possible comes from

* ``validity="table"``: the env's own :class:`~asp_gym.core.ValidityTable` (a model-based agent with the
  simulator as its model, like the expert; read from ``env.unwrapped.table``), or
* a learned :class:`~agents.validity_model.ValidityModel` (model-only planning; placements with a
  predicted validity below 0.5 are not followed).

``SearchConfig.time_budget_s`` bounds the planning time per episode, so that policies can be compared at
equal time per episode. When the search finds no complete sequence within the budget the agent takes the
policy's most probable allowed part at each step.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.graph_data import state_of_obs
from agents.search import SearchConfig, search_sequences

__all__ = ["SearchAgent", "DEFAULT_AGENT_SEARCH"]

DEFAULT_AGENT_SEARCH = SearchConfig(threshold=0.0, max_sequences=1, dive_states=8, batch_states=64,
                                    time_budget_s=0.05)
"""Deepest states first (up to 8 per network call until a complete sequence is found, then up to 64),
every allowed part followed (the policy orders, it does not prune), the best sequence kept, 50 ms per
episode."""


class SearchAgent:
    """A policy that plans each episode with a search ordered by another policy's probabilities.

    :param policy: a :class:`~agents.BCPolicy`, an :class:`~agents.rl.RLPolicy`, or any object with
        ``probabilities(obs, states, masks) -> array (len(states), P)`` and ``act(obs, info)``.
    :param env: the env the agent acts in (needed for ``validity="table"``).
    :param validity: ``"table"`` (the env's validity table) or a learned
        :class:`~agents.validity_model.ValidityModel`.
    :param search: search options (default :data:`DEFAULT_AGENT_SEARCH`); ``threshold`` applies to the
        policy's probabilities of the allowed parts.
    """

    def __init__(self, policy, *, env=None, validity: Any = "table", search: SearchConfig | None = None) -> None:
        if validity == "table" and env is None:
            raise ValueError("SearchAgent: validity='table' reads the env's validity table; pass env=")
        if validity != "table" and not callable(getattr(validity, "valid_probabilities", None)):
            raise TypeError("SearchAgent: validity must be 'table' or a learned ValidityModel "
                            f"(with valid_probabilities), got {type(validity).__name__}")
        self.policy, self.env, self.validity = policy, env, validity
        self.search = search or DEFAULT_AGENT_SEARCH
        self.robot = getattr(policy, "robot", None)
        self._plan: tuple[int, ...] | None = None
        self._start = 0
        self._planned = False
        self.last_plan = None  # the PlanResult of the current episode
        self.plan_seconds = 0.0
        self.planned_episodes = 0

    def check_robot(self, robot, where: str = "env") -> None:
        check = getattr(self.policy, "check_robot", None)
        if callable(check):
            check(robot, where)

    def reset(self, seed: int | None = None) -> None:
        self._plan = None
        self._planned = False
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(seed=seed)

    def _step_probabilities(self, obs, info):
        """``(num_parts, f)`` with ``f(states) -> (len(states), N)`` probabilities, -1 where not allowed."""
        assembly = info.get("assembly")
        n = int(np.asarray(obs["part_mask"]).sum())
        if self.validity == "table":
            table = self.env.unwrapped.table

            def allowed(states):
                return table.valid_action_masks(np.asarray(states, dtype=np.int64))
        else:
            if assembly is None:
                raise ValueError("SearchAgent with a learned validity model needs info['assembly'] (the part poses)")

            def allowed(states):
                return self.validity.valid_probabilities(assembly, states) >= 0.5

        from agents.bc_policy import BCPolicy

        if isinstance(self.policy, BCPolicy):
            # the network's probabilities; one evaluator per episode (its state-independent layers run once)
            network = self.policy.step_probabilities(assembly if assembly is not None else obs, "network")

        def f(states):
            ok = allowed(states)
            if isinstance(self.policy, BCPolicy):
                p = network(list(states))
            else:
                masks = np.zeros((len(states), len(obs["part_mask"])), dtype=bool)
                masks[:, :n] = ok
                masks[~masks.any(1), :n] = True  # a state with no allowed part: any distribution will do
                p = np.asarray(self.policy.probabilities(obs, states, masks))[:, :n]
            return np.where(ok, p, -1.0)

        return n, f

    def plan(self, obs, info):
        """Plan the rest of the episode from the state of ``obs``; returns the
        :class:`~agents.search.PlanResult` over the unplaced parts (their indices renumbered 0..m-1)."""
        t0 = time.perf_counter()
        n, f = self._step_probabilities(obs, info)
        self._f = f
        start = state_of_obs(obs)
        rest = [a for a in range(n) if not (start >> a) & 1]

        def evaluate(sub_states):  # the search runs over the unplaced parts only
            full = [start | sum(1 << rest[j] for j in range(len(rest)) if (s >> j) & 1) for s in sub_states]
            return f(full)[:, rest]

        res = search_sequences(evaluate, len(rest), threshold=float(self.search.threshold or 0.0),
                               config=self.search)
        self.plan_seconds += time.perf_counter() - t0
        self.planned_episodes += 1
        self.last_plan = res
        self._start = start
        self._planned = True
        self._plan = tuple(rest[j] for j in res[0].sequence) if res else None
        return res

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> int:
        """The next part of the episode's plan (planned at its first step), else the policy's most probable
        allowed part (the wrapped policy's own ``act`` when no part is allowed)."""
        info = info or {}
        state = state_of_obs(obs)
        if state == 0 or not self._planned:  # once per episode: equal planning time per episode
            self.plan(obs, info)
        seq = self._plan
        if seq is not None:
            k = (state & ~self._start).bit_count()
            if k < len(seq) and self._start | sum(1 << a for a in seq[:k]) == state:
                return int(seq[k])
        # no plan (the budget ran out first): the policy's most probable allowed part
        p = self._f([state])[0]
        return int(np.argmax(p)) if (p >= 0).any() else int(self.policy.act(obs, info))

    def with_search(self, **changes) -> SearchAgent:
        """The same agent with other search options (e.g. ``time_budget_s``)."""
        return SearchAgent(self.policy, env=self.env, validity=self.validity,
                           search=dataclasses.replace(self.search, **changes))
