"""The agents :func:`agents.benchmark` runs in each mode, built from the policy under test.

* greedy: the policy itself;
* model-only search: a :class:`~agents.search_agent.SearchAgent` ordered by the policy's OWN
  probabilities and allowed by its OWN validity -- a :class:`~agents.BCPolicy`'s learned validity model
  (``scorer("validity")``) when it has one, else its own probabilities at ``own_threshold``. Nothing of
  the env's table or MuJoCo is read, and ``info["action_mask"]`` is replaced by the unplaced parts;
* oracle search: the same ordering pruned by the env's table (:meth:`~agents.TableMask.from_env`,
  PRIVILEGED);
* the control: :class:`~agents.MaskedRandomPolicy` with a uniformly random search order, pruned by the
  env's table (PRIVILEGED).

:class:`PhasePolicy` is what the episodes run: it forwards to the agent, records the time and the states
of each plan, and hides the mask in the model-only mode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.benchmark_config import BenchmarkConfig
from agents.policies import MaskedRandomPolicy
from agents.search_agent import SearchAgent
from agents.step_scores import PolicyScorer, StepFunction, StepScorer, TableMask

__all__ = ["UnplacedParts", "RandomOrder", "PhasePolicy", "has_probabilities", "model_only_agent", "oracle_agent",
           "control_agent", "unplaced_mask"]


class _UnplacedFunction:
    forward_passes = 0

    def __init__(self, num_parts: int) -> None:
        self.num_parts = num_parts
        self._bits = np.arange(num_parts, dtype=np.int64)

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        s = np.asarray(list(states), dtype=np.int64)[:, None]
        return (((s >> self._bits) & 1) == 0).astype(np.float64)


def _num_parts(assembly: Any, obs: Mapping[str, np.ndarray] | None) -> int:
    n = getattr(assembly, "num_parts", None)
    return int(n) if n is not None else int(np.asarray(obs["part_mask"]).sum())


class UnplacedParts:
    """Every part not yet placed is allowed (1), placed parts are not (0): no validity information, the
    bits of the state alone."""

    privileged = False
    default_threshold = 0.5

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        return _UnplacedFunction(_num_parts(assembly, obs))


class _RandomFunction:
    forward_passes = 0

    def __init__(self, num_parts: int, rng: np.random.Generator) -> None:
        self.num_parts, self.rng = num_parts, rng

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        return self.rng.random((len(states), self.num_parts))


class RandomOrder:
    """Uniformly random step scores (the search order of a policy without probabilities); the k-th
    assembly bound draws from the stream ``(seed, k)``.

    :param seed: the seed of the streams.
    """

    privileged = False
    default_threshold = 0.0

    def __init__(self, seed: int) -> None:
        self.seed, self._bound = int(seed), 0

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        self._bound += 1
        return _RandomFunction(_num_parts(assembly, obs), np.random.default_rng([self.seed, self._bound]))


class _AtThreshold:
    """``scorer`` with another default threshold (the threshold at which it allows a step)."""

    def __init__(self, scorer: StepScorer, threshold: float) -> None:
        self.scorer, self.privileged, self.default_threshold = scorer, scorer.privileged, float(threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        return self.scorer.for_assembly(assembly, obs)


def has_probabilities(policy) -> bool:
    """Whether a search can be ordered by the policy: a BCPolicy's ``scorer`` or ``probabilities``."""
    return callable(getattr(policy, "scorer", None)) or callable(getattr(policy, "probabilities", None))


def model_only_agent(policy, config: BenchmarkConfig) -> tuple[SearchAgent, str]:
    """The model-only search agent of ``policy`` (which :func:`has_probabilities`) and what it is given."""
    if callable(getattr(policy, "scorer", None)):  # a BCPolicy: its network orders the search
        if getattr(policy, "validity", None) is not None:
            return (SearchAgent(policy, policy.scorer("validity", seed=None), search=config.search),
                    "its network's order, its learned validity model's steps (p >= 0.5); no env table")
        allowed = _AtThreshold(policy.scorer("network", seed=None), config.own_threshold)
        given = f"its network's order, the steps its network gives p >= {config.own_threshold}; no env table"
        return SearchAgent(policy, allowed, search=config.search), given
    order = PolicyScorer(policy, UnplacedParts())
    allowed = PolicyScorer(policy, UnplacedParts(), default_threshold=config.own_threshold)
    given = f"its probabilities' order, the steps they give p >= {config.own_threshold}; no env table"
    return SearchAgent(policy, allowed, search=config.search, order=order), given


def oracle_agent(policy, env, config: BenchmarkConfig) -> tuple[SearchAgent, str]:
    """PRIVILEGED: the search of ``policy`` pruned by ``env``'s validity table, and what it is given."""
    return (SearchAgent(policy, TableMask.from_env(env), search=config.search),
            "its probabilities' order; PRIVILEGED: the env's validity table prunes the search")


def control_agent(env, config: BenchmarkConfig) -> tuple[SearchAgent, str]:
    """The control: masked-random with a random search order, pruned by ``env``'s table (PRIVILEGED)."""
    seed = config.episode_seed
    return (SearchAgent(MaskedRandomPolicy(seed), TableMask.from_env(env), search=config.search,
                        order=RandomOrder(seed)),
            "a uniformly random order; PRIVILEGED: the env's validity table prunes the search")


def unplaced_mask(obs: Mapping[str, np.ndarray]) -> np.ndarray:
    """The int8 mask of the parts of ``obs`` not yet placed: what the observation itself shows, nothing of
    the env's validity."""
    from agents.graph_data import state_of_obs

    real = np.asarray(obs["part_mask"]).astype(bool)
    placed = (state_of_obs(obs) >> np.arange(len(real), dtype=np.int64)) & 1
    return (real & (placed == 0)).astype(np.int8)


class PhasePolicy:
    """The policy the episodes of one mode run: ``agent`` with the time and evaluated states of each of its
    plans recorded (:attr:`plans`); in the model-only mode the env's ``info["action_mask"]`` is replaced by
    :func:`unplaced_mask` (every unplaced part), so that an agent which acts among a mask (MaskablePPO)
    still acts, without the env's validity.

    :param agent: the agent (the policy itself, or a :class:`~agents.search_agent.SearchAgent`).
    :param mode: one of :data:`agents.benchmark_config.MODES`, or ``"control"``.
    """

    def __init__(self, agent, mode: str) -> None:
        self.agent, self.mode = agent, mode
        self.plans: list[tuple[float, int]] = []  # (seconds, states evaluated) per plan
        self._last = None

    def check_robot(self, robot, where: str = "env") -> None:
        check = getattr(self.agent, "check_robot", None)
        if callable(check):
            check(robot, where)

    def reset(self, seed: int | None = None) -> None:
        reset = getattr(self.agent, "reset", None)
        if callable(reset):
            try:
                reset(seed=seed)
            except TypeError:
                reset()

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> int:
        if self.mode == "model-only":
            info = {**{k: v for k, v in (info or {}).items() if k != "action_mask"},
                    "action_mask": unplaced_mask(obs)}
        action = self.agent.act(obs, info)
        last = getattr(self.agent, "last_plan", None)
        if last is not None and last is not self._last:
            self._last = last
            self.plans.append((float(last.elapsed_s), int(last.states_evaluated)))
        return action
