"""A fitted feasibility scorer: ``scorer(assembly) -> float`` (higher = more likely feasible), its threshold,
and safe persistence.

Checkpoint layout (``torch.save`` of plain data, read back with ``weights_only=True``, so loading never runs
pickled code)::

    {"format": "asp_gym.feasibility", "version": 1, "config": FeasibilityConfig.to_dict(),
     "threshold": float, "threshold_info": {...}, "robot": {...},
     "network": {"config": ..., "state_dict": ...} | None,    # the Graph Assembly Network, if used
     "validity_model": {...} | None, "flow": {"features": F, "state_dict": ...} | None,
     "ocsvm": {...} | None, "train_info": {...}, "versions": {...},
     "search": {"max_states": int}}                            # the best sequence score's budget

Files written before the method-specific options were nested hold a flat ``config`` (``input``,
``ocsvm_nu``, ``binary``); :meth:`FeasibilityScorer.load` maps those keys to ``vectors``, ``ocsvm.nu`` and
``set_size.binary``, so they still load.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from agents.checkpoint import (
    CheckpointError,
    _check_shapes,
    check_output_file,
    library_versions,
    read_payload,
    robot_from_plain,
    robot_to_plain,
    same_robot,
)
from agents.feasibility.best_sequence import EXACT_MAX_PARTS, SEARCH_MAX_STATES
from agents.feasibility.config import FeasibilityConfig
from agents.feasibility.flow import DensityFlow
from agents.feasibility.inputs import assembly_vectors
from agents.feasibility.ocsvm import OneClassModel
from agents.feasibility.score_functions import (
    BestSequenceScore,
    FinalStabilityScore,
    JointScore,
    ScoreFunction,
    VectorScore,
)
from agents.metrics import as_jsonable
from agents.step_scores import ValidityScorer
from agents.validity_model import ValidityModel
from agents.validity_model3d import ValidityModel3D
from asp_gym.assembly import Assembly
from asp_gym.assembly3d import Assembly3D
from asp_gym.files import atomic_path
from asp_gym.sim.robot import get_robot

if TYPE_CHECKING:
    from agents.model import GraphAssemblyNetwork

__all__ = ["FEASIBILITY_FORMAT", "FEASIBILITY_VERSION", "FeasibilityScorer", "MAX_SEARCH_STATES",
           "NETWORK_SEARCH_MAX_STATES", "NETWORK_EXACT_MAX_PARTS", "JOINT_FLOOR"]

FEASIBILITY_FORMAT = "asp_gym.feasibility"
FEASIBILITY_VERSION = 1
MAX_SEARCH_STATES = 1_000_000
"""Largest ``max_states`` a scorer accepts (the search keeps a few kB per expanded state of a 24-part
assembly, so this bounds its memory to a few GB)."""
NETWORK_SEARCH_MAX_STATES = 2_000
"""Default ``max_states`` of the ``"set_size"`` method, whose every state is a forward pass of the Graph
Assembly Network (the others default to :data:`~agents.feasibility.best_sequence.SEARCH_MAX_STATES`)."""
JOINT_FLOOR = -1e9
"""The ``"joint"`` score of a frame that does not stand when finished (``set_size.final_stability``): far
below any standardised score, and finite (metrics such as scikit-learn's ROC AUC refuse infinities)."""
NETWORK_EXACT_MAX_PARTS = {"flat": 0}
"""Largest assembly the ``"set_size"`` method scores exactly, per level of its network (every ``2^N`` state
in one batched forward pass: 8 ms at 3-7 parts, 0.3 s at 8-12 on one core for the 3D graph, measured in
session 10). The flat level keeps the budgeted search (0), under which its committed figures were measured;
a level not listed uses :data:`~agents.feasibility.best_sequence.EXACT_MAX_PARTS`."""


class FeasibilityScorer:
    """How likely an assembly is to be feasible, from a model fitted by :func:`agents.fit_feasibility`.

    ``scorer(assembly)`` returns the score (higher = more likely feasible; what it means depends on the
    method: a log-likelihood for ``"flow"``, a decision value for ``"ocsvm"``, a best sequence score in
    [0, 1] for ``"set_size"`` and ``"validity"``). ``predict(assembly)`` is ``score >= threshold``. Any
    such callable plugs into :class:`asp_gym.wrappers.FeasibilityFilter`.

    The best sequence score (``"validity"``, ``"set_size"`` and the ``"validity"`` vectors of flow and ocsvm)
    is exact for small assemblies (``"set_size"``: per level, :data:`NETWORK_EXACT_MAX_PARTS`; none on the
    flat level); for large ones it comes from the planner's search under a budget of
    ``max_states`` expanded states, and is a lower bound when the budget cuts the search (see
    :mod:`agents.feasibility.best_sequence`). Memory and time stay bounded for any assembly size.

    :param config: the :class:`~agents.feasibility.config.FeasibilityConfig` it was fitted with.
    :param threshold: decision threshold on the score.
    :param network: the Graph Assembly Network (latent inputs, set-size planner), if the method uses one.
    :param validity: the learned validity model of the assemblies' level (flat or 3D), if the method uses one.
    :param flow: the fitted :class:`~agents.feasibility.flow.DensityFlow` (``"flow"``).
    :param ocsvm: the fitted :class:`~agents.feasibility.ocsvm.OneClassModel` (``"ocsvm"``).
    :param robot: the robot of the training data (scores are meaningful for that robot only).
    :param threshold_info: how the threshold was chosen (rule, validation rates).
    :param train_info: fitting history and timings.
    :param max_states: the best sequence score's search budget (expanded states per assembly, 1 to
        :data:`MAX_SEARCH_STATES`; None: :data:`NETWORK_SEARCH_MAX_STATES` for ``"set_size"`` and
        ``"joint"``, else :data:`~agents.feasibility.best_sequence.SEARCH_MAX_STATES`); saved with the scorer.
    :param joint_scale: ``"joint"`` only: the two scores' medians and interquartile ranges on the feasible
        training records (:func:`~agents.feasibility.score_functions.joint_scale`); saved with the scorer.
    """

    def __init__(self, config: FeasibilityConfig, threshold: float, *, network: GraphAssemblyNetwork | None = None,
                 validity: ValidityModel | ValidityModel3D | None = None, flow: DensityFlow | None = None,
                 ocsvm: OneClassModel | None = None, robot=None, threshold_info: dict | None = None,
                 train_info: dict | None = None, max_states: int | None = None,
                 joint_scale: dict | None = None) -> None:
        self.config = config
        if isinstance(threshold, (bool, np.bool_)) or not isinstance(threshold, numbers.Real) or threshold != threshold:
            raise ValueError(f"FeasibilityScorer: threshold={threshold!r} ({type(threshold).__name__}) must be a real "
                             "number, not NaN")
        self.threshold = float(threshold)
        self.network = network.eval() if network is not None else None
        self.validity = validity.eval() if validity is not None else None
        self.flow = flow.eval() if flow is not None else None
        self.ocsvm = ocsvm
        self.robot = get_robot(robot)
        self.threshold_info = threshold_info or {}
        self.train_info = train_info or {}
        if max_states is None:
            max_states = NETWORK_SEARCH_MAX_STATES if config.method in ("set_size", "joint") else SEARCH_MAX_STATES
        if (isinstance(max_states, bool) or not isinstance(max_states, (int, np.integer))
                or not 1 <= max_states <= MAX_SEARCH_STATES):
            raise ValueError(f"FeasibilityScorer: max_states={max_states!r} must be an integer in [1, "
                             f"{MAX_SEARCH_STATES:_}]")
        self.max_states = int(max_states)
        self._network_scorer = None  # built at the first set-size score
        m = config.method
        if config.uses_network and network is None:
            raise ValueError(f"FeasibilityScorer: method {config.name} needs a network")
        if config.uses_validity_model and validity is None:
            raise ValueError(f"FeasibilityScorer: method {config.name} needs a validity model")
        if m in ("flow", "joint") and flow is None or m == "ocsvm" and ocsvm is None:
            raise ValueError(f"FeasibilityScorer: method {config.name} needs its fitted {m}")
        self.joint_scale = joint_scale  # set by fit_feasibility before the first "joint" score

    @property
    def method(self) -> str:
        return self.config.method

    @property
    def name(self) -> str:
        """The variant name, e.g. ``"flow[latent, thesis]"``."""
        return self.config.name

    def __repr__(self) -> str:
        return f"FeasibilityScorer({self.name}, threshold={self.threshold:.4g}, robot={self.robot.name!r})"

    # ------------------------------------------------------------------------------------------ scoring
    def check_robot(self, robot, where: str = "assemblies") -> None:
        """Raise :class:`~agents.RobotMismatchError` unless ``robot`` is the robot the scorer was fitted for
        (scores of another robot's assemblies mean nothing).

        :param robot: a :class:`~asp_gym.sim.RobotSpec` or a registered name.
        :param where: what uses ``robot``, for the message.
        """
        from agents.bc_policy import RobotMismatchError

        other = get_robot(robot)
        if not same_robot(other, self.robot):
            raise RobotMismatchError(
                f"this feasibility scorer was fitted for robot {self.robot.name!r} (base at "
                f"{tuple(self.robot.base_pos_m)} m, yaw {self.robot.base_yaw_deg} deg), but the {where} uses "
                f"{other.name!r} (base at {tuple(other.base_pos_m)} m, yaw {other.base_yaw_deg} deg); fit a "
                f"scorer on a dataset generated with --robot {other.name}")

    def vectors(self, assemblies: Sequence[Assembly]) -> np.ndarray:
        """The per-assembly vectors the flow / one-class SVM model (N, F)."""
        return assembly_vectors(self.config.vectors, assemblies, network=self.network, validity=self.validity,
                                robot=self.robot, max_states=self.max_states)

    def scores(self, assemblies, *, robot=None) -> np.ndarray:
        """Scores (N,) float64 of many assemblies (batched where the method allows).

        :param assemblies: assemblies, or records with ``.assembly`` (a dataset of
            :func:`experts.load_dataset`, or its directory).
        :param robot: the robot the assemblies are for (default: the dataset's robot when ``assemblies``
            is a dataset); checked against the scorer's.
        :raises RobotMismatchError: (a ValueError) when that robot is not the scorer's.
        :raises TypeError: for an item that is neither an Assembly nor a record.
        """
        if isinstance(assemblies, (str, os.PathLike)):
            import experts

            assemblies = experts.load_dataset(assemblies)
        if isinstance(assemblies, (Assembly, Assembly3D)):
            raise TypeError(f"FeasibilityScorer.scores: expected a sequence of assemblies, got one "
                            f"{type(assemblies).__name__}; call scorer(assembly) for one")
        if robot is None:
            robot = getattr(assemblies, "robot", None)  # a dataset knows the robot its records are for
            where = f"dataset {assemblies.path}" if getattr(assemblies, "path", None) is not None else "dataset"
        else:
            where = "assemblies"
        if robot is not None:
            self.check_robot(robot, where=where)
        return self._score_function()([_as_assembly(a, i) for i, a in enumerate(assemblies)])

    def _score_function(self) -> ScoreFunction:
        """What :meth:`scores` computes for the method (built per call: ``max_states`` may change)."""
        m = self.method
        if m == "flow":
            return VectorScore(self.vectors, self.flow.log_likelihood)
        if m == "ocsvm":
            return VectorScore(self.vectors, self.ocsvm.decision)
        if m == "validity":
            return BestSequenceScore(ValidityScorer(self.validity), max_states=self.max_states,
                                     exact_max_parts=EXACT_MAX_PARTS)
        stands = self.config.set_size.final_stability
        if m == "joint":
            if self.joint_scale is None:
                raise ValueError(f"FeasibilityScorer: {self.name} has no joint_scale (fit it with fit_feasibility)")
            score = JointScore(self.set_size_function(), VectorScore(self.vectors, self.flow.log_likelihood),
                               self.joint_scale)
            return FinalStabilityScore(score, floor=JOINT_FLOOR) if stands else score
        return FinalStabilityScore(self.set_size_function()) if stands else self.set_size_function()

    def set_size_function(self) -> ScoreFunction:
        """The network planner's best sequence score (``"set_size"``, ``"joint"``), without the final-stability
        floor."""
        if self._network_scorer is None:  # one scorer for the scorer's lifetime, not one policy per assembly
            from agents.step_scores import NetworkScorer

            self._network_scorer = NetworkScorer(self.network, self.robot, seed=None)
        # the set-size planner at threshold 0: on the flat level always the budgeted search (every state a
        # forward pass); on the others exact up to EXACT_MAX_PARTS parts (all 2^N states in one batched pass)
        level = self.network.config.features.level
        return BestSequenceScore(self._network_scorer, max_states=self.max_states,
                                 exact_max_parts=NETWORK_EXACT_MAX_PARTS.get(level, EXACT_MAX_PARTS))

    def __call__(self, assembly: Assembly | Assembly3D) -> float:
        """The score of one assembly (higher = more likely feasible)."""
        return float(self.scores([assembly])[0])

    def predict(self, assembly: Assembly | Assembly3D) -> bool:
        """Whether the assembly is predicted feasible (``score >= threshold``)."""
        return self(assembly) >= self.threshold

    def log_likelihood_parts(self, assemblies: Sequence[Assembly]) -> dict[str, np.ndarray]:
        """``{"total", "base", "logdet"}`` of the flow's log-likelihood (thesis Fig. 5.15); flow only."""
        if self.flow is None:
            raise ValueError(f"log_likelihood_parts: {self.name} has no flow")
        total, base, logdet = self.flow.log_likelihood(self.vectors(list(assemblies)), parts=True)
        return {"total": total, "base": base, "logdet": logdet}

    def explain(self, assembly: Assembly):
        """Why the assembly is predicted infeasible, from the validity model's predicted table (the same
        explanation :func:`experts.explain_infeasible` gives from the simulator's table), or None when this
        scorer has no validity model."""
        if self.validity is None:
            return None
        from experts import explain_infeasible

        return explain_infeasible(assembly, table=self.validity.predict_table(assembly), robot=self.robot)

    # --------------------------------------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike) -> Path:
        """Write the scorer to ``path`` atomically (parent directories are created)."""
        path = check_output_file(path, "feasibility scorer")
        net = None
        if self.network is not None:
            net = {"config": self.network.config.to_dict(),
                   "state_dict": {k: v.detach().clone() for k, v in self.network.state_dict().items()}}
        flow = None
        if self.flow is not None:
            flow = {"features": self.flow.features,
                    "state_dict": {k: v.detach().clone() for k, v in self.flow.state_dict().items()}}
        payload = {"format": FEASIBILITY_FORMAT, "version": FEASIBILITY_VERSION,
                   "config": self.config.to_dict(), "threshold": self.threshold,
                   "threshold_info": as_jsonable(self.threshold_info), "robot": robot_to_plain(self.robot),
                   "network": net, "validity_model": self.validity.to_plain() if self.validity else None,
                   "flow": flow, "ocsvm": self.ocsvm.to_plain() if self.ocsvm is not None else None,
                   "train_info": as_jsonable(self.train_info), "versions": library_versions(),
                   "search": {"max_states": self.max_states}, "joint_scale": self.joint_scale}
        with atomic_path(path) as tmp:  # a temporary file next to it, replacing it only when complete
            torch.save(payload, tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> FeasibilityScorer:
        """Read a scorer written by :meth:`save` (safely: ``weights_only=True``).

        :raises CheckpointNotFoundError: (a FileNotFoundError) when ``path`` does not exist.
        :raises CheckpointError: (a ValueError) when the file is a directory, corrupt, not a feasibility scorer, of another version, or does
            not fit its config (the message names the file).
        """
        path = Path(path)
        d = read_payload(path, FEASIBILITY_FORMAT, FEASIBILITY_VERSION, "feasibility scorer",
                         hints={"asp_gym.bc": " (that is a policy checkpoint: load it with agents.BCPolicy.load)"})
        try:
            cfg = FeasibilityConfig.from_dict(_current_layout(d["config"]))
            net = None
            if d.get("network"):
                from agents.model import GraphAssemblyNetwork, NetworkConfig  # on use: PyG takes seconds

                ncfg = NetworkConfig.from_dict(d["network"]["config"])
                _check_shapes(ncfg, d["network"]["state_dict"])  # before building: no huge hostile network
                net = GraphAssemblyNetwork(ncfg)
                net.load_state_dict(d["network"]["state_dict"], strict=True)
            vm = _validity_from_plain(d["validity_model"]) if d.get("validity_model") else None
            flow = None
            if d.get("flow"):
                flow = DensityFlow(int(d["flow"]["features"]), cfg.flow)
                flow.load_state_dict(d["flow"]["state_dict"], strict=True)
            oc = OneClassModel.from_plain(d["ocsvm"]) if d.get("ocsvm") else None
            threshold = float(d["threshold"])
            if not math.isfinite(threshold):
                raise ValueError(f"threshold {threshold} is not finite")
            return cls(cfg, threshold, network=net, validity=vm, flow=flow, ocsvm=oc,
                       robot=robot_from_plain(d.get("robot")), threshold_info=d.get("threshold_info") or {},
                       train_info=d.get("train_info") or {},
                       max_states=(d.get("search") or {}).get("max_states"), joint_scale=d.get("joint_scale"))
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError, OverflowError) as exc:
            raise CheckpointError(f"{path}: incompatible {FEASIBILITY_FORMAT} file ({type(exc).__name__}: {exc})") from None


_OLD_LAYOUT = {"input": ("vectors",), "ocsvm_nu": ("ocsvm", "nu"), "binary": ("set_size", "binary")}
"""Fields of the first, flat FeasibilityConfig layout and where they live now."""


def _current_layout(config: dict) -> dict:
    """A stored ``FeasibilityConfig.to_dict()`` in the current layout: a checkpoint written with the flat
    layout (``input``, ``ocsvm_nu`` and ``binary`` at the top) has them moved to ``vectors``,
    ``ocsvm.nu`` and ``set_size.binary``."""
    out = dict(config)
    for old, new in _OLD_LAYOUT.items():
        if old in out:
            value = out.pop(old)
            if len(new) == 1:
                out.setdefault(new[0], value)
            else:
                out[new[0]] = {new[1]: value, **dict(out.get(new[0]) or {})}
    return out


def _validity_from_plain(d: dict) -> ValidityModel | ValidityModel3D:
    """The stored validity model, of its level: a 3D one carries ``"level": "frames3d"``, a flat one no level."""
    if d.get("level", "flat") == "frames3d":
        return ValidityModel3D.from_plain(d)
    return ValidityModel.from_plain(d)


def _as_assembly(a: Any, i: int) -> Assembly | Assembly3D:
    """The assembly of item ``i``: an Assembly or Assembly3D, or a record's ``.assembly``."""
    if isinstance(a, (Assembly, Assembly3D)):
        return a
    inner = getattr(a, "assembly", None)
    if isinstance(inner, (Assembly, Assembly3D)):
        return inner
    raise TypeError(f"FeasibilityScorer: item {i} is a {type(a).__name__}; expected an asp_gym Assembly (or "
                    "Assembly3D) or a record with .assembly (what experts.load_dataset returns)")
