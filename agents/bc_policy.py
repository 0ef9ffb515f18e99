"""The behaviour-cloned policy: a trained Graph Assembly Network (and, by default, a learned validity
model) as a sequence planner (:meth:`BCPolicy.plan`) and as a step-by-step policy (:meth:`BCPolicy.act`).

Step probabilities (:attr:`SearchConfig.head <agents.search.SearchConfig.head>`, the named heads of
:data:`agents.step_scores.HEAD_REGISTRY`; :meth:`BCPolicy.scorer` builds the head's
:class:`~agents.step_scores.StepScorer`, which :func:`agents.plan` follows):

* ``"network"``: the network's output, the probability that placing a part now is an expert action (the
  thesis);
* ``"validity"``: the learned :class:`~agents.validity_model.ValidityModel`'s probability that the
  placement is valid for the robot, from the part poses alone (the network is not used);
* ``"network_min_validity"``: the smaller of the two (the network ranks and steers the search).

A complete sequence is an expert sequence exactly when each of its steps is valid, so each head retrieves
the executable sequences; measured on this environment, ``"validity"`` is both the more accurate and the
faster (benchmarks/README.md), and it is the default when the policy has a validity model.

A policy knows the robot it was trained for (:attr:`BCPolicy.robot`, stored in checkpoints). Features use
that robot's base frame; acting in an env with another robot raises :class:`RobotMismatchError`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.checkpoint import (
    CheckpointError,
    check_output_file,
    load_checkpoint,
    robot_from_plain,
    robot_to_plain,
    same_robot,
    save_checkpoint,
)
from agents.graph_data import AssemblyTensors, state_of_obs
from agents.metrics import as_jsonable
from agents.model import GraphAssemblyNetwork
from agents.search import PlanResult, SearchConfig, plan
from agents.step_scores import Pruned, StepFunction, StepScorer, TableMask, head_spec
from agents.validity_model import ValidityModel
from agents.validity_model3d import ValidityModel3D
from asp_gym.assembly import Assembly
from asp_gym.overrides import with_changes
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["BCPolicy", "RobotMismatchError", "POLICY_MODES"]

POLICY_MODES = ("plan", "greedy")
"""Choices of :class:`BCPolicy` ``mode``."""


class RobotMismatchError(ValueError):
    """A policy was used with an env or assembly source whose robot differs from the one it was trained for."""


class BCPolicy:
    """A trained Graph Assembly Network (+ optional learned validity model) as a planner and a policy.

    :param model: the network (put in eval mode).
    :param validity: optional learned :class:`~agents.validity_model.ValidityModel` (flat level) or
        :class:`~agents.validity_model3d.ValidityModel3D` (``frames3d``), kept in checkpoints; it must be for
        the same robot.
    :param search: how :meth:`plan` (and ``mode="plan"``) searches (:class:`~agents.search.SearchConfig`);
        its ``head`` and ``threshold`` default to ``"validity"`` at 0.5 with a validity model, else
        ``"network"`` at the thesis's 0.5.
    :param mode: how :meth:`act` chooses: ``"plan"`` (default) plans once at the start of an episode and
        follows the top-ranked sequence (greedy if the episode leaves it); ``"greedy"`` takes the unplaced
        part with the highest step probability in the current state.
    :param use_action_mask: let :meth:`act` restrict its choice to ``info["action_mask"]`` (off by default:
        planning is model-only, and :meth:`act` never reads the mask unless this is set).
    :param robot: the robot the policy was trained for (a :class:`~asp_gym.sim.RobotSpec` or name; None:
        the validity model's robot, else the default robot).
    :param train_info: training history and settings (kept in checkpoints).
    """

    def __init__(self, model: GraphAssemblyNetwork, *, validity: ValidityModel | None = None,
                 search: SearchConfig | None = None, mode: str = "plan", use_action_mask: bool = False,
                 robot: RobotSpec | str | None = None, train_info: dict[str, Any] | None = None) -> None:
        if mode not in POLICY_MODES:
            raise ValueError(f"BCPolicy: mode={mode!r} is not one of {POLICY_MODES}")
        if robot is None and validity is not None:
            robot = validity.robot
        self.robot = get_robot(robot)
        if validity is not None and not same_robot(validity.robot, self.robot):
            raise RobotMismatchError(f"BCPolicy: the validity model is for robot {validity.robot.name!r}, the "
                                     f"network for {self.robot.name!r}; fit both on the same dataset")
        self.validity = validity.eval() if validity is not None else None
        search = search or SearchConfig()
        head = search.head or ("validity" if validity is not None else "network")
        spec = head_spec(head)
        spec.check(self.validity)
        threshold = spec.default_threshold if search.threshold is None else search.threshold
        self.search = dataclasses.replace(search, head=head, threshold=float(threshold))
        self.model = model.eval()
        self.mode = mode
        self.use_action_mask = bool(use_action_mask)
        self.train_info = train_info or {}
        self._episode_plan: tuple[int, ...] | None = None

    @property
    def head(self) -> str:
        """The step probability the policy follows (see the module docstring)."""
        return self.search.head

    @property
    def threshold(self) -> float:
        """The planner threshold lambda."""
        return self.search.threshold

    @property
    def config(self):
        """The network's :class:`~agents.model.NetworkConfig`."""
        return self.model.config

    def with_search(self, search: SearchConfig | None = None, **changes) -> BCPolicy:
        """The same trained models with another search configuration.

        :param search: the new :class:`~agents.search.SearchConfig` (default: the policy's).
        :param changes: its fields to replace (:func:`asp_gym.with_changes`); a new ``head`` without a
            ``threshold`` takes that head's default threshold.
        """
        search = _changed(self.search if search is None else search, changes, "BCPolicy.with_search")
        return BCPolicy(self.model, validity=self.validity, search=search, mode=self.mode,
                        use_action_mask=self.use_action_mask, robot=self.robot, train_info=self.train_info)

    # ------------------------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike, meta: dict[str, Any] | None = None):
        """Write a checkpoint (weights, configs, robot, versions, training info) to ``path`` (atomically)."""
        check_output_file(path, "checkpoint")
        m = {"policy": {"mode": self.mode, "use_action_mask": self.use_action_mask},
             "search": self.search.to_dict(),
             "robot": robot_to_plain(self.robot),
             "train_info": as_jsonable(self.train_info)}
        if meta:
            m.update(as_jsonable(meta))
        if self.validity is not None:
            m["validity_model"] = self.validity.to_plain()
        return save_checkpoint(path, self.model, m)

    @classmethod
    def load(cls, path: str | os.PathLike, search: SearchConfig | None = None, *, mode: str | None = None,
             use_action_mask: bool | None = None, **changes) -> BCPolicy:
        """Load a checkpoint written by :meth:`save` (safely, ``weights_only=True``).

        :param search: replaces the stored search configuration.
        :param mode: replaces the stored ``mode`` (None: keep it).
        :param use_action_mask: replaces the stored ``use_action_mask`` (None: keep it).
        :param changes: fields of the search configuration (stored or ``search``) to replace
            (:func:`asp_gym.with_changes`), as for :meth:`with_search`.
        :raises FileNotFoundError, ValueError: see :func:`agents.checkpoint.load_checkpoint`; a ValueError
            for an unknown change.
        """
        if search is not None or changes:  # a bad change is refused before the file is read
            _changed(search or SearchConfig(), changes, "BCPolicy.load")
        model, info = load_checkpoint(path)
        meta = info.get("meta", {}) or {}
        kw: dict[str, Any] = {k: v for k, v in (meta.get("policy", {}) or {}).items() if k in ("mode", "use_action_mask")}
        try:
            robot = robot_from_plain(meta.get("robot"))
            validity = None
            if "validity_model" in meta:
                stored = meta["validity_model"]
                model_class = ValidityModel3D if stored.get("level") == "frames3d" else ValidityModel
                validity = model_class.from_plain(stored)
                if "robot" not in meta["validity_model"]:
                    validity.robot = robot
            if search is None:
                stored = dict(meta.get("search") or {})
                if "fallback_thresholds" in stored:
                    stored["fallback_thresholds"] = tuple(stored["fallback_thresholds"])
                search = SearchConfig(**stored)
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
            raise CheckpointError(f"{path}: incompatible policy checkpoint ({type(exc).__name__}: {exc})") from None
        kw.update({k: v for k, v in (("mode", mode), ("use_action_mask", use_action_mask)) if v is not None})
        search = _changed(search, changes, "BCPolicy.load")
        return cls(model, validity=validity, search=search, robot=robot, train_info=meta.get("train_info", {}), **kw)

    # ------------------------------------------------------------------------------- inference
    def check_robot(self, robot: RobotSpec | str | None, where: str = "env") -> None:
        """Raise :class:`RobotMismatchError` unless ``robot`` is the policy's robot."""
        other = get_robot(robot)
        if not same_robot(other, self.robot):
            raise RobotMismatchError(
                f"this policy was trained for robot {self.robot.name!r} (base at {tuple(self.robot.base_pos_m)} m, "
                f"yaw {self.robot.base_yaw_deg} deg), but the {where} uses {other.name!r} (base at "
                f"{tuple(other.base_pos_m)} m, yaw {other.base_yaw_deg} deg); train on a dataset generated "
                f"with --robot {other.name}")

    def scorer(self, head: str | None = None, *, seed: int | None = 0) -> StepScorer:
        """The :class:`~agents.step_scores.StepScorer` of ``head`` over this policy's models, built by the
        head registry (:data:`~agents.step_scores.HEAD_REGISTRY`), with the head's default threshold.

        :param head: a registered head name (default: the policy's).
        :param seed: seed of stochastic features (random encodings / permutation ablations only; None:
            torch's global RNG).
        """
        return head_spec(head or self.head).build(self.model, self.validity, robot=self.robot, seed=seed)

    def probabilities(self, source, states: Sequence[int] = (0,), head: str | None = None) -> np.ndarray:
        """Step probabilities (len(states), N) for states of one assembly.

        :param source: an Assembly (any head), or its ``AssemblyGraph``/``AssemblyTensors``/env observation
            (``"network"`` only: the validity model needs the part poses).
        :param head: a registered head name (default: the policy's).
        """
        return self.step_probabilities(source, head)([int(s) for s in states])

    def step_probabilities(self, source, head: str | None = None) -> StepFunction:
        """A function ``f(states) -> (len(states), N)`` of step probabilities for many states of one
        assembly; the network's state-independent layers run once per call of this method, so a search
        over one assembly's states should reuse ``f``.

        :param source: as for :meth:`probabilities`.
        :param head: a registered head name (default: the policy's).
        """
        return self.scorer(head, seed=None).for_assembly(source)

    def plan(self, assembly, search: SearchConfig | None = None, *, validate=None, seed: int = 0,
             **changes) -> PlanResult:
        """Complete sequences of Algorithm 1, ranked by sequence score (best first): :func:`agents.plan` over
        :meth:`scorer`.

        :param assembly: an :class:`~asp_gym.assembly.Assembly` (or, for ``head="network"``, its
            ``AssemblyGraph``, an ``AssemblyTensors`` or an env observation).
        :param search: the search configuration (default: the policy's).
        :param changes: its fields to replace (:func:`asp_gym.with_changes`), e.g.
            ``plan(a, threshold=0.3, max_sequences=1)``; a new ``head`` without a ``threshold`` takes that
            head's default threshold.
        :param validate: optional :class:`~asp_gym.core.ValidityTable`: prune the actions the simulator's
            table rejects (privileged, :class:`~agents.step_scores.TableMask`; not model-only any more).
        :param seed: seed of stochastic features (random encodings / permutation ablations only).
        """
        cfg = _changed(self.search if search is None else search, changes, "BCPolicy.plan")
        scorer = self.scorer(cfg.head, seed=seed)
        if validate is not None:
            scorer = Pruned(scorer, TableMask(validate))
        return plan(scorer, assembly, cfg)

    # ------------------------------------------------------------------------------- policy protocol
    def reset(self, seed: int | None = None) -> None:
        """Forget the current episode's plan."""
        self._episode_plan = None

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> int:
        """The part to place next in the env observation ``obs`` (see ``mode``).

        Reads the part poses from ``info["assembly"]`` when present (``AssemblySeq-v0`` provides it; the
        validity heads need it) and checks the robot name ``info["robot"]`` against the policy's robot
        (:func:`agents.evaluate` also compares the env's base pose). Reads
        ``info["action_mask"]`` only with ``use_action_mask=True``.

        :raises RobotMismatchError: when ``info["robot"]`` names another robot.
        """
        info = info or {}
        if "robot" in info and info["robot"] != self.robot.name:  # the env reports its robot by name
            self.check_robot(info["robot"])
        source = info.get("assembly")
        if not isinstance(source, Assembly) and getattr(source, "level", None) != "frames3d":
            if head_spec(self.head).needs_validity:
                raise ValueError(f"BCPolicy.act with head={self.head!r} needs info['assembly'] (the part poses); "
                                 "AssemblySeq-v0 puts it there")
            source = AssemblyTensors.from_obs(obs, self.robot)
        n = source.num_parts
        state = state_of_obs(obs)
        mask = np.array([not (state >> i) & 1 for i in range(n)], dtype=bool)
        if self.use_action_mask and "action_mask" in info:
            mask &= np.asarray(info["action_mask"][:n]).astype(bool)
        if self.mode == "plan":
            if state == 0 or self._episode_plan is None:  # as self.plan(source, max_sequences=1)
                search = _changed(self.search, {"max_sequences": 1}, "BCPolicy.act")
                plans = plan(self.scorer(search.head, seed=0), source, search)
                self._episode_plan = plans[0].sequence if plans else None
            seq = self._episode_plan
            if seq is not None:
                k = state.bit_count()
                prefix = sum(1 << a for a in seq[:k])
                if prefix == state and k < n and mask[seq[k]]:
                    return int(seq[k])
        p = self.scorer(self.head, seed=None).for_assembly(source)([state])[0]  # as self.probabilities
        if not mask.any():
            mask = np.array([not (state >> i) & 1 for i in range(n)], dtype=bool)
        if not mask.any():
            return 0
        p = np.where(mask, p, -math.inf)
        return int(np.argmax(p))


def _changed(search: SearchConfig, changes: dict[str, Any], where: str) -> SearchConfig:
    """``search`` with ``changes`` (:func:`asp_gym.with_changes`); a new head without a threshold gets
    None, the head's default."""
    if "head" in changes and "threshold" not in changes:
        changes = {**changes, "threshold": None}
    return with_changes(search, changes, where=where)
