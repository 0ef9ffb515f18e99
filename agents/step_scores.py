"""Step scorers: the step probabilities a planner follows, as values.

A :class:`StepScorer`, for one assembly, maps a batch of states to (B, N) step probabilities, the
probability that placing part ``a`` in state ``s`` is a good step::

    f = scorer.for_assembly(assembly)      # per-assembly work (the network's shared layers) runs once
    f([0, 0b001, 0b101])                   # -> array (3, N); f.num_parts, f.forward_passes

:func:`agents.plan` runs Algorithm 1 over any scorer, at ``SearchConfig.threshold`` or, when that is None,
at the scorer's own :attr:`~StepScorer.default_threshold`. The implementations:

* :class:`NetworkScorer` -- the Graph Assembly Network's per-part sigmoid head (the thesis: the probability
  that the step is an expert action);
* :class:`ValidityScorer` -- the learned :class:`~agents.validity_model.ValidityModel` (the probability
  that the step is valid for the robot, from the part poses alone);
* :class:`MinScorer` -- the smaller of two scorers' probabilities;
* :class:`TableMask` -- **privileged**: the simulator's own :class:`~asp_gym.core.ValidityTable` (1 for a
  valid step, 0 otherwise); planning with it is not model-only (``privileged = True``);
* :class:`Pruned` -- a scorer's probabilities where another scorer allows the step, -1 (never followed)
  elsewhere;
* :class:`PolicyScorer` -- an adapter around an env policy with ``probabilities(obs, states, masks)``
  (e.g. an :class:`~agents.rl.RLPolicy`) over the steps another scorer allows.

The named heads of a :class:`~agents.bc_policy.BCPolicy` (``SearchConfig.head``, the CLI's ``--head`` and
checkpoints) are the registry :data:`HEAD_REGISTRY`: each name says how to build its scorer from a
policy's network and validity model, and its default threshold.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import torch

from agents.validity_model import ValidityModel
from asp_gym.assembly import Assembly
from asp_gym.core import ValidityTable
from asp_gym.sim.robot import RobotSpec, get_robot

if TYPE_CHECKING:  # the network's modules import PyG (seconds): on use only
    from agents.graph_data import AssemblyTensors
    from agents.model import GraphAssemblyNetwork

__all__ = [
    "StepFunction",
    "StepScorer",
    "NetworkScorer",
    "ValidityScorer",
    "MinScorer",
    "TableMask",
    "Pruned",
    "PolicyScorer",
    "Head",
    "HEAD_REGISTRY",
    "HEADS",
    "head_spec",
]

NOT_ALLOWED = -1.0
"""The probability :class:`Pruned` gives a step it rules out: below every threshold in [0, 1]."""


@runtime_checkable
class StepFunction(Protocol):
    """Step probabilities of many states of ONE assembly: ``f(states) -> array (len(states), num_parts)``.

    :ivar num_parts: N.
    :ivar forward_passes: network evaluations run so far (0 for scorers without a network).
    """

    num_parts: int
    forward_passes: int

    def __call__(self, states: Sequence[int]) -> np.ndarray: ...


@runtime_checkable
class StepScorer(Protocol):
    """Step probabilities for any assembly (see the module docstring).

    :ivar default_threshold: the threshold lambda :func:`agents.plan` follows when the search config gives
        none.
    :ivar privileged: True when the scores read the simulator's ground truth (not model-only planning).
    """

    default_threshold: float
    privileged: bool

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        """The :class:`StepFunction` of one assembly.

        :param assembly: the :class:`~asp_gym.assembly.Assembly` (a scorer may accept more: see its class).
        :param obs: the env observation, when planning inside an episode (read by :class:`PolicyScorer`,
            and by :class:`NetworkScorer` when ``assembly`` is None).
        """
        ...


# ------------------------------------------------------------------------------------ the network
class _NetworkFunction:
    """Batched network evaluation of states of one assembly (static tensors and shared layers cached)."""

    def __init__(self, model: GraphAssemblyNetwork, tensors: AssemblyTensors, generator=None) -> None:
        from agents.graph_data import collate

        self.model = model
        self.num_parts = tensors.num_parts
        tmpl = collate([tensors], [0], [0], features=model.config.features, generator=generator)
        self.tmpl = tmpl
        self.tensors = tensors
        self.pstatic = tmpl.x_part[:, :, 1:tmpl.x_part.shape[-1] - model.config.features.status_dim]
        with torch.inference_mode():
            self.shared = model.shared_surfaces(tmpl)
        self.forward_passes = 0

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        from agents.graph_data import DenseBatch, part_inputs

        b = len(states)
        t = self.tmpl
        gi = torch.zeros(b, dtype=torch.long)
        batch = DenseBatch(
            x_surface=t.x_surface, relation=t.relation, surface_mask=t.surface_mask, surface_part=t.surface_part,
            graph_index=gi,
            x_part=part_inputs([self.tensors], gi, torch.as_tensor(list(states), dtype=torch.long),
                               self.pstatic.expand(b, -1, -1), self.model.config.features),
            part_mask=torch.ones(b, self.num_parts, dtype=torch.bool),
        )
        with torch.inference_mode():
            p = torch.sigmoid(self.model.forward_dense(batch, self.shared))
        self.forward_passes += 1
        return p.numpy().astype(np.float64)


class NetworkScorer:
    """The Graph Assembly Network's per-part sigmoid head (thesis Sec. 4.3): the probability that placing
    the part now is an expert action.

    :param model: the network (put in eval mode).
    :param robot: the robot whose base frame the features use (a :class:`~asp_gym.sim.RobotSpec` or name;
        None: the default robot).
    :param seed: seed of stochastic features (random encodings / permutation ablations only), fresh for
        each assembly; None: torch's global RNG.
    :param default_threshold: lambda when the search config gives none (the thesis's 0.5).
    """

    privileged = False

    def __init__(self, model: GraphAssemblyNetwork, robot: RobotSpec | str | None = None, *, seed: int | None = 0,
                 default_threshold: float = 0.5) -> None:
        self.model = model.eval() if model.training else model
        self.robot = get_robot(robot)
        self.seed = seed
        self.default_threshold = float(default_threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        """:param assembly: an Assembly, AssemblyGraph, AssemblyTensors or env observation (None: ``obs``)."""
        from agents.graph_data import AssemblyTensors

        tensors = AssemblyTensors.coerce(assembly if assembly is not None else obs, self.robot)
        stochastic = self.model.config.features.stochastic and self.seed is not None
        generator = torch.Generator().manual_seed(self.seed) if stochastic else None
        return _NetworkFunction(self.model, tensors, generator)


# ------------------------------------------------------------------------------ the validity model
class _ValidityFunction:
    forward_passes = 0

    def __init__(self, model: ValidityModel, assembly: Assembly) -> None:
        self.model, self.assembly, self.num_parts = model, assembly, assembly.num_parts

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        return self.model.valid_probabilities(self.assembly, states)


class ValidityScorer:
    """The learned :class:`~agents.validity_model.ValidityModel`: the probability that the step is valid
    for the robot, from the part poses alone (no simulator).

    :param model: the fitted validity model.
    :param default_threshold: lambda when the search config gives none (0.5).
    """

    privileged = False

    def __init__(self, model: ValidityModel, *, default_threshold: float = 0.5) -> None:
        self.model = model.eval() if model.training else model  # eval() clears the model's per-assembly cache
        self.default_threshold = float(default_threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        """:param assembly: the assembly of the model's level (the model reads the part poses): an
            :class:`~asp_gym.assembly.Assembly`, or an :class:`~asp_gym.assembly3d.Assembly3D` for a
            :class:`~agents.validity_model3d.ValidityModel3D`."""
        if not isinstance(assembly, getattr(self.model, "assembly_type", Assembly)):
            raise ValueError(f"the learned validity model needs the Assembly (it reads the part poses), got a "
                             f"{type(assembly).__name__}; pass the Assembly (AssemblySeq-v0 puts it in "
                             "info['assembly']) or plan with head='network'")
        return _ValidityFunction(self.model, assembly)


# ------------------------------------------------------------------------------------ combinations
class _MinFunction:
    def __init__(self, first: StepFunction, second: StepFunction) -> None:
        _check_same_parts(first, second, "MinScorer")
        self.first, self.second, self.num_parts = first, second, first.num_parts

    @property
    def forward_passes(self) -> int:
        return self.first.forward_passes + self.second.forward_passes

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        return np.minimum(self.first(states), self.second(states))


class MinScorer:
    """The smaller of two scorers' probabilities (e.g. the network capped by the validity model).

    :param first: one scorer.
    :param second: the other.
    :param default_threshold: lambda when the search config gives none (None: the smaller of the two
        scorers' defaults).
    """

    def __init__(self, first: StepScorer, second: StepScorer, *, default_threshold: float | None = None) -> None:
        self.first, self.second = first, second
        self.privileged = bool(first.privileged or second.privileged)
        self.default_threshold = float(min(first.default_threshold, second.default_threshold)
                                       if default_threshold is None else default_threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        return _MinFunction(self.first.for_assembly(assembly, obs), self.second.for_assembly(assembly, obs))


class _TableFunction:
    forward_passes = 0

    def __init__(self, table: ValidityTable) -> None:
        self.table, self.num_parts = table, table.num_parts

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        return self.table.valid_action_masks(np.asarray(states, dtype=np.int64)).astype(np.float64)


class TableMask:
    """PRIVILEGED: the simulator's own :class:`~asp_gym.core.ValidityTable` as step probabilities, 1 for a
    valid step and 0 otherwise. A planner that reads it is not model-only: it uses the ground truth the
    env computes with MuJoCo (like the expert).

    :param table: the table of the assembly to be planned.
    """

    privileged = True
    default_threshold = 0.5

    def __init__(self, table: ValidityTable) -> None:
        self.table: ValidityTable | None = table
        self._env = None

    @classmethod
    def from_env(cls, env) -> TableMask:
        """PRIVILEGED: the table of ``env``'s current episode (``env.unwrapped.table``, read when an assembly
        is bound, so one mask serves every episode of ``env``)."""
        mask = cls.__new__(cls)
        mask.table, mask._env = None, env
        return mask

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        """:param assembly: the assembly the table is of (its size is checked), or None."""
        table = self.table if self._env is None else getattr(self._env.unwrapped, "table", None)
        if table is None:
            raise ValueError("TableMask.from_env: the env has no current validity table; reset it first")
        n = getattr(assembly, "num_parts", None)
        if n is not None and n != table.num_parts:
            raise ValueError(f"TableMask: the table has {table.num_parts} parts, the assembly {n}; pass the "
                             "table of the assembly being planned")
        return _TableFunction(table)


class _PrunedFunction:
    def __init__(self, scores: StepFunction, allowed: StepFunction, threshold: float) -> None:
        _check_same_parts(scores, allowed, "Pruned")
        self.scores, self.allowed, self.threshold, self.num_parts = scores, allowed, threshold, scores.num_parts

    @property
    def forward_passes(self) -> int:
        return self.scores.forward_passes + self.allowed.forward_passes

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        ok = self.allowed(states) >= self.threshold
        return np.where(ok, self.scores(states), NOT_ALLOWED)


class Pruned:
    """``scorer``'s probabilities where ``by`` allows the step (its probability reaches its default
    threshold), :data:`NOT_ALLOWED` (-1, never followed) elsewhere.

    :param scorer: the scorer that ranks the allowed steps (its default threshold is this one's).
    :param by: the scorer that allows steps, e.g. :class:`TableMask` or :class:`ValidityScorer`.
    """

    def __init__(self, scorer: StepScorer, by: StepScorer) -> None:
        self.scorer, self.by = scorer, by
        self.privileged = bool(scorer.privileged or by.privileged)
        self.default_threshold = float(scorer.default_threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        allowed = self.by.for_assembly(assembly, obs)
        return _PrunedFunction(self.scorer.for_assembly(assembly, obs), allowed, self.by.default_threshold)


class _PolicyFunction:
    def __init__(self, policy, obs: Mapping[str, np.ndarray], allowed: StepFunction, threshold: float,
                 assembly: Any = None) -> None:
        self.policy, self.obs, self.allowed, self.threshold = policy, obs, allowed, threshold
        # a policy whose probabilities take the env's info gets the assembly (the 3D level's stable / held
        # flags of other states come from its geometry)
        self.extra = {"info": {"assembly": assembly}} if assembly is not None and "info" in inspect.signature(
            policy.probabilities).parameters else {}
        self.num_parts = int(np.asarray(obs["part_mask"]).sum())
        self.slots = len(obs["part_mask"])
        self.calls = 0

    @property
    def forward_passes(self) -> int:
        return self.calls + self.allowed.forward_passes

    def __call__(self, states: Sequence[int]) -> np.ndarray:
        n = self.num_parts
        masks = np.zeros((len(states), self.slots), dtype=bool)
        masks[:, :n] = self.allowed(states) >= self.threshold
        masks[~masks.any(1), :n] = True  # a state with no allowed part: any distribution will do
        self.calls += 1
        return np.asarray(self.policy.probabilities(self.obs, states, masks, **self.extra))[:, :n]


class PolicyScorer:
    """An env policy's per-part probabilities as a scorer: ``policy.probabilities(obs, states, masks)``
    (an :class:`~agents.rl.RLPolicy`: its action distribution or Q-values) with ``masks`` the steps
    ``allowed`` permits; it needs the episode's observation (``for_assembly(assembly, obs)``).

    :param policy: any object with ``probabilities(obs, states, masks) -> array (len(states), P)``.
    :param allowed: the scorer whose allowed steps (probability at least its default threshold) form the
        masks, e.g. :class:`TableMask` or :class:`ValidityScorer`.
    :param default_threshold: lambda when the search config gives none (0: the policy orders the steps,
        it does not prune them).
    """

    def __init__(self, policy, allowed: StepScorer, *, default_threshold: float = 0.0) -> None:
        if not callable(getattr(policy, "probabilities", None)):
            raise TypeError(f"PolicyScorer: {type(policy).__name__} has no probabilities(obs, states, masks)")
        self.policy, self.allowed = policy, allowed
        self.privileged = bool(allowed.privileged)
        self.default_threshold = float(default_threshold)

    def for_assembly(self, assembly: Any, obs: Mapping[str, np.ndarray] | None = None) -> StepFunction:
        if obs is None:
            raise ValueError("PolicyScorer needs the env observation: plan(..., obs=obs)")
        return _PolicyFunction(self.policy, obs, self.allowed.for_assembly(assembly, obs),
                               self.allowed.default_threshold, assembly)


def _check_same_parts(a: StepFunction, b: StepFunction, where: str) -> None:
    if a.num_parts != b.num_parts:
        raise ValueError(f"{where}: the two scorers see {a.num_parts} and {b.num_parts} parts; bind them to the "
                         "same assembly")


# --------------------------------------------------------------------------------- named heads
@dataclass(frozen=True)
class Head:
    """A named step probability of a :class:`~agents.bc_policy.BCPolicy`.

    :param name: the name (``SearchConfig.head``, ``--head``, checkpoints).
    :param default_threshold: its default lambda.
    :param needs_validity: whether it needs the policy's learned validity model (and so the Assembly).
    :param summary: one line for documentation and help.
    :param make: ``make(network, validity, robot, seed, threshold) -> StepScorer`` over a policy's models.
    """

    name: str
    default_threshold: float
    needs_validity: bool
    summary: str
    make: Callable[[GraphAssemblyNetwork, ValidityModel | None, Any, int | None, float], StepScorer]

    def check(self, validity: ValidityModel | None) -> None:
        """Raise ValueError when the head needs a validity model and there is none."""
        if self.needs_validity and validity is None:
            raise ValueError(f"head={self.name!r} needs a learned validity model: train with agents.train_bc(data) "
                             "(the default) or pass BCPolicy(..., validity=...)")

    def build(self, network: GraphAssemblyNetwork, validity: ValidityModel | None, *,
              robot: RobotSpec | str | None = None, seed: int | None = 0) -> StepScorer:
        """The head's scorer over a policy's models (see :class:`NetworkScorer` for ``robot`` and ``seed``)."""
        self.check(validity)
        return self.make(network, validity, robot, seed, self.default_threshold)


HEAD_REGISTRY: Mapping[str, Head] = MappingProxyType({h.name: h for h in (
    Head("network", 0.5, False, "the network's probability that the step is an expert action (the thesis)",
         lambda net, val, robot, seed, t: NetworkScorer(net, robot, seed=seed, default_threshold=t)),
    Head("validity", 0.5, True, "the learned validity model's probability that the step is valid for the robot "
         "(the network is not used)",
         lambda net, val, robot, seed, t: ValidityScorer(val, default_threshold=t)),
    Head("network_min_validity", 0.05, True, "the smaller of the two (the network only ranks and steers, so "
         "every step it does not rule out is followed)",
         lambda net, val, robot, seed, t: MinScorer(NetworkScorer(net, robot, seed=seed), ValidityScorer(val),
                                                    default_threshold=t)),
)})
"""The named heads: name -> :class:`Head` (how to build its scorer, its default threshold)."""
HEADS: tuple[str, ...] = tuple(HEAD_REGISTRY)
"""The head names, in registry order (choices of :attr:`agents.search.SearchConfig.head`)."""


def head_spec(name: str) -> Head:
    """The registered :class:`Head` called ``name``; ValueError naming the choices otherwise."""
    try:
        return HEAD_REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"head={name!r} is not one of {HEADS}") from None
