"""Acting with search: a policy's per-part probabilities order the planner's depth-first search.

:class:`SearchAgent` acts by planning at the start of each episode with :func:`agents.plan`: from the
current state it expands the parts a validity scorer allows, deepest state first and in the order of an
ordering scorer's probabilities, and keeps the complete sequence with the best score (the smallest step
probability along it). The ordering only orders the search; which placements are possible comes from the
validity scorer, any :class:`~agents.step_scores.StepScorer` (a step is allowed when its probability
reaches the scorer's default threshold), e.g.

* ``TableMask.from_env(env)``: PRIVILEGED, the env's own :class:`~asp_gym.core.ValidityTable` (a
  model-based agent with the simulator as its model, like the expert), or
* ``ValidityScorer(model)``: a learned :class:`~agents.validity_model.ValidityModel` (model-only
  planning; placements with a predicted validity below 0.5 are not followed).

The ordering is a :class:`~agents.bc_policy.BCPolicy`'s network (:meth:`~agents.bc_policy.BCPolicy.scorer`)
or, for any other policy with ``probabilities(obs, states, masks)`` (an :class:`~agents.rl.RLPolicy`: its
action distribution or Q-values over the allowed parts), a :class:`~agents.step_scores.PolicyScorer`.

``SearchConfig.time_budget_s`` bounds the planning time per episode (the scorers' per-assembly setup
included), so that policies can be compared at equal time per episode. When the search finds no complete
sequence within the budget the agent takes the policy's most probable allowed part at each step.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.graph_data import state_of_obs
from agents.search import PlanResult, SearchConfig, plan
from agents.step_scores import PolicyScorer, Pruned, StepFunction, StepScorer
from asp_gym.overrides import with_changes

__all__ = ["SearchAgent", "DEFAULT_AGENT_SEARCH"]

DEFAULT_AGENT_SEARCH = SearchConfig(threshold=0.0, max_sequences=1, dive_states=8, batch_states=64,
                                    time_budget_s=0.05)
"""Deepest states first (up to 8 per network call until a complete sequence is found, then up to 64),
every allowed part followed (the policy orders, it does not prune), the best sequence kept, 50 ms per
episode."""


class SearchAgent:
    """A policy that plans each episode with a search ordered by another policy's probabilities.

    :param policy: a :class:`~agents.BCPolicy`, an :class:`~agents.rl.RLPolicy`, or any object with
        ``act(obs, info)`` (taken when no part is allowed) and, unless ``order`` is given,
        ``probabilities(obs, states, masks) -> array (len(states), P)``.
    :param validity: the :class:`~agents.step_scores.StepScorer` that allows placements, e.g. the
        privileged ``TableMask.from_env(env)`` or a learned ``ValidityScorer(model)``.
    :param search: search options (default :data:`DEFAULT_AGENT_SEARCH`); ``threshold`` applies to the
        ordering probabilities of the allowed parts (None: 0).
    :param order: the scorer that orders the search (default: ``policy.scorer("network")`` when the policy
        has one, as a BCPolicy does, else ``PolicyScorer(policy, validity)``).
    """

    def __init__(self, policy, validity: StepScorer, *, search: SearchConfig | None = None,
                 order: StepScorer | None = None) -> None:
        if not callable(getattr(validity, "for_assembly", None)):
            raise TypeError(f"SearchAgent: validity must be a StepScorer (e.g. TableMask.from_env(env) or "
                            f"ValidityScorer(model)), got {type(validity).__name__}")
        if order is None:
            make = getattr(policy, "scorer", None)
            order = make("network", seed=None) if callable(make) else PolicyScorer(policy, validity)
        self.policy, self.validity, self.order = policy, validity, order
        search = search or DEFAULT_AGENT_SEARCH
        self.search = search if search.threshold is not None else dataclasses.replace(search, threshold=0.0)
        self.scorer = Pruned(order, by=validity)
        self.robot = getattr(policy, "robot", None)
        self._plan: tuple[int, ...] | None = None
        self._planned = False
        self._start = 0
        self._source: tuple[Any, Any] = (None, None)  # (assembly, obs) of the plan, for the fallback
        self._step: StepFunction | None = None
        self.last_plan: PlanResult | None = None  # the PlanResult of the current episode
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

    def plan(self, obs, info) -> PlanResult:
        """Plan the rest of the episode from the state of ``obs``; returns the
        :class:`~agents.search.PlanResult` (sequences of the unplaced parts)."""
        t0 = time.perf_counter()
        assembly = (info or {}).get("assembly")
        start = state_of_obs(obs)
        complete = getattr(self.order, "policy", None) is self.policy and getattr(self.policy, "observation", None)
        if callable(complete):  # e.g. an RLPolicy: the inputs its training env added, from info["assembly"]
            obs = complete(obs, info)
        res = plan(self.scorer, assembly, self.search, obs=obs, start=start)
        self._step = None
        self._source = (assembly, obs)
        self.plan_seconds += time.perf_counter() - t0
        self.planned_episodes += 1
        self.last_plan = res
        self._start = start
        self._planned = True
        self._plan = res[0].sequence if res else None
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
        if self._step is None:
            self._step = self.scorer.for_assembly(*self._source)
        p = self._step([state])[0]
        return int(np.argmax(p)) if (p >= 0).any() else int(self.policy.act(obs, info))

    def with_search(self, search: SearchConfig | None = None, **changes) -> SearchAgent:
        """The same agent with other search options.

        :param search: the new :class:`~agents.search.SearchConfig` (default: the agent's).
        :param changes: its fields to replace (:func:`asp_gym.with_changes`), e.g. ``time_budget_s=0.1``.
        """
        search = with_changes(self.search if search is None else search, changes, where="SearchAgent.with_search")
        return SearchAgent(self.policy, self.validity, search=search, order=self.order)
