"""The options of :func:`agents.benchmark`: :class:`BenchmarkConfig` (keyword changes apply through
:func:`asp_gym.overrides.with_changes`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from agents.search import SearchConfig
from agents.search_agent import DEFAULT_AGENT_SEARCH
from asp_gym.checks import check_bool, check_choice, check_float, check_int

__all__ = ["BenchmarkConfig", "MODES"]

MODES = ("greedy", "model-only", "oracle")
"""The ways a policy is scored (:attr:`BenchmarkConfig.modes`): ``greedy`` (its own ``act``),
``model-only`` (a search over its own probabilities, allowed by its own validity; no env table) and
``oracle`` (a search pruned by the env's validity table: PRIVILEGED)."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """How :func:`agents.benchmark` scores a policy.

    :param modes: which of :data:`MODES` to run for the policy (the masked-random control is ``control``).
    :param control: also run the control row, masked-random + oracle search, once per split.
    :param seeds: training seeds of a trainer ``f(train, val, seed=...)`` (one run when it takes no seed);
        figures are the mean over the seeds with a t interval.
    :param episode_seed: episode ``i`` resets with ``episode_seed + i``; it also seeds the masked-random
        control and its random search order.
    :param search: the search of the two search modes (:data:`~agents.search_agent.DEFAULT_AGENT_SEARCH`:
        every allowed part followed, deepest states first, 50 ms per episode).
    :param own_threshold: model-only search for a policy without its own validity model: a step is taken
        as valid when the policy's own probability reaches this.
    :param max_assemblies: score at most this many records of each split (None: all; a trainer's ``train``
        and ``val`` are given whole).
    :param name: the agent's name in the tables (None: its class or function name).
    :param progress: progress bars on stderr (and while a suite split is generated).
    """

    modes: tuple[str, ...] = MODES
    control: bool = True
    seeds: tuple[int, ...] = (0, 1, 2)
    episode_seed: int = 0
    search: SearchConfig = DEFAULT_AGENT_SEARCH
    own_threshold: float = 0.5
    max_assemblies: int | None = None
    name: str | None = None
    progress: bool = False

    def __post_init__(self) -> None:
        where = "BenchmarkConfig"
        object.__setattr__(self, "modes", tuple(self.modes))
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if not self.modes:
            raise ValueError(f"{where}.modes: empty; give some of {MODES}")
        for m in self.modes:
            check_choice(f"{where}.modes", m, MODES)
        if not self.seeds:
            raise ValueError(f"{where}.seeds: empty; give at least one training seed, e.g. (0, 1, 2)")
        for s in self.seeds:
            check_int(f"{where}.seeds", s, lo=0)
        check_bool(f"{where}.control", self.control)
        check_int(f"{where}.episode_seed", self.episode_seed, lo=0)
        if not isinstance(self.search, SearchConfig):
            raise ValueError(f"{where}.search: must be an agents.SearchConfig, got {type(self.search).__name__}")
        check_float(f"{where}.own_threshold", self.own_threshold, lo=0.0, hi=1.0)
        check_int(f"{where}.max_assemblies", self.max_assemblies, lo=1, optional=True, hint="None for all")
        if self.name is not None and not (isinstance(self.name, str) and self.name.strip()):
            raise ValueError(f"{where}.name={self.name!r}: must be a non-empty string or None")
        check_bool(f"{where}.progress", self.progress)

    def to_dict(self) -> dict[str, Any]:
        """The options as plain JSON values."""
        return {"modes": list(self.modes), "control": self.control, "seeds": list(self.seeds),
                "episode_seed": self.episode_seed, "search": self.search.to_dict(),
                "own_threshold": self.own_threshold,
                "max_assemblies": self.max_assemblies, "name": self.name}

