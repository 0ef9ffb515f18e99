"""``fit_feasibility``: fit any of the feasibility scorers from expert records."""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

from agents.feasibility.config import FeasibilityConfig
from agents.feasibility.flow import DensityFlow, fit_flow
from agents.feasibility.inputs import assembly_vectors
from agents.feasibility.ocsvm import OneClassModel, fit_ocsvm
from agents.feasibility.scorer import FeasibilityScorer
from agents.feasibility.thresholds import balanced_threshold, quantile_threshold, rates
from agents.metrics import roc_auc
from agents.runtime import torch_threads
from agents.validity_model import ValidityModelConfig
from agents.validity_model3d import ValidityModel3DConfig
from asp_gym.overrides import with_changes
from asp_gym.sim.robot import get_robot

__all__ = ["fit_feasibility", "default_config", "hold_out", "LEVEL_DEFAULTS"]

LEVEL_DEFAULTS: dict[str, dict[str, Any]] = {
    "frames3d": {"vectors": "latent", "set_size": {"final_stability": True}}}
"""The fields of :func:`default_config` that differ from ``FeasibilityConfig()`` per level. On ``"frames3d"``
the method stays ``"validity"``: the 3D learned validity model's best sequence score, the best on the
frames3d-v0 ``val`` split (ROC AUC 0.998 against 0.985 for ``joint[latent, relational, final stability]``,
benchmarks/results/feasibility_frames3d.json); ``"set_size"`` and ``"joint"`` reject a finished frame that
does not stand (``set_size.final_stability``), and the flow, the one-class SVM and ``"joint"`` model the
network's latent (``vectors="latent"``, as measured for ``"joint"``; ``flow[validity]``, 0.980 on ``val``,
is chosen with ``vectors="validity"``)."""


def _checked_robot(records, robot, policy, val_records, cfg: FeasibilityConfig, level: str):
    """The robot of the fit; a given policy must come with held-out ``val_records`` and fit the robot and level."""
    if policy is not None and val_records is None:
        raise ValueError("fit_feasibility: with policy=..., pass val_records= (records the policy was not trained "
                         "on, e.g. agents.feasibility.hold_out(records)): the threshold must come from records no "
                         "model was fitted on")
    if robot is None:
        robot = getattr(records, "robot", None) or (policy.robot if policy is not None else None)
    robot = get_robot(robot)
    if policy is not None:
        policy.check_robot(robot, where="records")
        if cfg.uses_network and policy.model.config.features.level != level:
            raise ValueError(f"fit_feasibility: the policy's network reads {policy.model.config.features.level!r} "
                             f"assemblies, the records are {level!r}; pass a policy trained on {level} records")
    return robot


def fit_feasibility(records, method: str | None = None, *, policy=None, config: FeasibilityConfig | None = None,
                    seed: int = 0, val_records=None, robot=None, progress: bool = True,
                    **changes: Any) -> FeasibilityScorer:
    """Fit a feasibility scorer on expert records (trained on the feasible ones only, unless it is the
    binary set-size baseline).

    With no options this returns the best scorer measured for the records' level, with the threshold that
    keeps 99% of held-out feasible assemblies (records no model was fitted on):

    * flat level (benchmarks/README.md, feasibility): the learned validity model fitted on feasible
      assemblies, scoring the best sequence its predictions allow;
    * ``"frames3d"`` (benchmarks/results/feasibility_frames3d.json): :data:`LEVEL_DEFAULTS` (the 3D learned
      validity model's best sequence score, ``method="validity"``, as on the flat level).
      The methods that need a validity model (``"validity"``, ``vectors="validity"``) fit the 3D one there
      (:func:`agents.validity_model3d.fit_validity_model3d`, ``set_terms="rule"``: given the level's analytic
      stability rule), with the fields ``validity_model`` shares with
      :class:`~agents.validity_model3d.ValidityModel3DConfig` (``max_opening_mm`` does not apply: the 3D
      model reads the robot's gripper opening).

    The thesis's flow is ``fit_feasibility(records, "flow", vectors="latent", network="thesis")``.

    :param records: what :func:`experts.load_dataset` returns (or a split of it, or any sequence of records
        with ``.assembly``, ``.feasible``, ``.table`` and ``.solution``), or a dataset path.
    :param method: one of :data:`~agents.feasibility.config.METHODS` (the same as the change ``method=``).
    :param policy: a trained :class:`~agents.BCPolicy` whose network (latent, set-size planner) and validity
        model are reused; when None, what the method needs is trained on ``records``.
    :param config: a :class:`~agents.feasibility.config.FeasibilityConfig` (default: the level's defaults,
        :func:`default_config`).
    :param seed: seeds the split, the networks and the flow.
    :param val_records: explicit validation records for the threshold (and the flow's epoch); they must be
        records no given model was trained on. Needed with ``policy`` (whose training records this function
        cannot know); without a policy, ``config.val_fraction`` of ``records`` is held out from every model
        fitted here.
    :param robot: the robot of the data (default: ``records.robot``, else the policy's, else the default).
    :param progress: show progress bars on stderr while the network and the validity model train;
        False keeps fitting silent.
    :param changes: fields of ``config`` to replace (:func:`asp_gym.with_changes`), e.g.
        ``vectors="latent"``, ``keep_rate=0.98``, ``flow={"num_layers": 8}`` (a nested config takes an
        instance or a dict of its own fields), ``set_size={"binary": True}``.
    :raises TypeError: when ``records`` is not a sequence of expert records.
    :raises ValueError: for an unknown method or option, no feasible records, the binary baseline without
        infeasible records, the ``"mixed"`` rule without infeasible validation records, a policy without
        ``val_records``, a policy for another robot or level, or a method the records' level cannot run.
    """
    if isinstance(records, (str, os.PathLike)):
        import experts

        records = experts.load_dataset(records)
    recs = _check_records(records)
    vals = _check_records(val_records) if val_records is not None else None
    level = _records_level(recs + (vals or []))
    cfg = _config(config, method, changes, level)
    _check_level(cfg, level)
    robot = _checked_robot(records, robot, policy, val_records, cfg, level)
    t0 = time.perf_counter()
    train, val = _train_and_validation(cfg, recs, vals, seed)
    val_labels = np.array([r.feasible for r in val], dtype=bool)
    info: dict[str, Any] = {"train_feasible": sum(bool(r.feasible) for r in train),
                            "train_infeasible": sum(not r.feasible for r in train),
                            "val_feasible": int(val_labels.sum()), "val_infeasible": int((~val_labels).sum()),
                            "seed": int(seed)}
    with torch_threads(cfg.num_threads):
        network, validity = _components(cfg, policy, train, robot, seed, progress, info)
        flow, oc = _fit_vector_model(cfg, train, val, network, validity, robot, seed, info)
        scorer = FeasibilityScorer(cfg, 0.0, network=network, validity=validity, flow=flow, ocsvm=oc, robot=robot)
        if cfg.method == "joint":
            scorer.joint_scale = _joint_scale(scorer, train, info)
        val_scores = scorer.scores([r.assembly for r in val])
    _set_threshold(scorer, val_scores, val_labels)
    info["wall_seconds"] = time.perf_counter() - t0
    scorer.train_info = info
    return scorer


def default_config(level: str = "flat") -> FeasibilityConfig:
    """The default configuration of :func:`fit_feasibility` for assemblies of ``level``
    (``FeasibilityConfig()`` on the flat level, with :data:`LEVEL_DEFAULTS` applied on the others)."""
    return FeasibilityConfig(**LEVEL_DEFAULTS.get(level, {}))


def _config(config: FeasibilityConfig | None, method: str | None, changes: dict[str, Any],
            level: str) -> FeasibilityConfig:
    """``config`` (default: the level's defaults) with ``method`` and the keyword ``changes`` applied."""
    if config is None:
        config = default_config(level)
    elif not isinstance(config, FeasibilityConfig):
        raise TypeError(f"fit_feasibility: config is a {type(config).__name__}; expected a FeasibilityConfig "
                        "(or None for the defaults)")
    if method is not None:
        changes = {"method": method, **changes}
    return with_changes(config, changes, where="fit_feasibility")


def _check_level(cfg: FeasibilityConfig, level: str) -> None:
    """Refuse, in one line, a method the level cannot run (final stability needs the 3D level's rule; the
    learned validity model exists for the flat and frames3d levels)."""
    if level == "flat" and cfg.method in ("set_size", "joint") and cfg.set_size.final_stability:
        raise ValueError("fit_feasibility: set_size.final_stability=True needs frames3d records (the flat level has "
                         "no stability rule)")
    if level not in ("flat", "frames3d") and cfg.uses_validity_model:
        raise ValueError(f"fit_feasibility: {cfg.name} needs a learned validity model, which exists for the flat and "
                         f"frames3d levels only, not {level!r}; use method='set_size', or 'flow' / 'ocsvm' with "
                         "vectors='latent'")


def _records_level(recs: list) -> str:
    """The one level of the records (``"flat"`` when there are none)."""
    levels = {r.assembly.level for r in recs}
    if len(levels) > 1:
        raise ValueError(f"fit_feasibility: the records mix levels {sorted(levels)}; fit one scorer per level")
    return levels.pop() if levels else "flat"


def _train_and_validation(cfg: FeasibilityConfig, recs: list, val_records, seed: int) -> tuple[list, list]:
    """The training and validation records (a seeded split unless ``val_records`` is given), checked to
    hold what the method and the threshold rule need."""
    if val_records is None:
        train, val = _split(recs, cfg.val_fraction, cfg.threshold_rule == "mixed", np.random.default_rng(seed))
    else:
        train, val = recs, list(val_records)
    n_train = sum(bool(r.feasible) for r in train)
    n_val = sum(bool(r.feasible) for r in val)
    if recs and not any(r.feasible for r in recs):
        raise ValueError(f"fit_feasibility: need feasible records, but all {len(recs)} are infeasible; the scorers "
                         "learn from feasible assemblies: use a dataset with feasible ones (asp-gym generate "
                         "--infeasible-fraction below 1)")
    if not n_train or not n_val:
        raise ValueError(f"fit_feasibility: need feasible records to train on and to hold out (got "
                         f"{n_train} for training, {n_val} for validation of {len(recs)}); "
                         "pass more records or val_records")
    if cfg.set_size.binary and all(r.feasible for r in train):
        raise ValueError("fit_feasibility: set_size.binary=True needs infeasible records in the training data "
                         "(generate with --infeasible-fraction > 0)")
    if cfg.threshold_rule == "mixed" and all(r.feasible for r in val):
        raise ValueError("fit_feasibility: threshold_rule='mixed' needs infeasible validation records; use "
                         "threshold_rule='quantile' to choose the threshold from feasible records only")
    return train, val


def _fit_vector_model(cfg: FeasibilityConfig, train: list, val: list, network, validity, robot, seed: int,
                      info: dict) -> tuple[DensityFlow | None, OneClassModel | None]:
    """The flow or the one-class SVM on the vectors of the feasible training assemblies (None, None for
    the methods that model no vectors)."""
    if cfg.method not in ("flow", "ocsvm", "joint"):
        return None, None
    t = time.perf_counter()
    xt = assembly_vectors(cfg.vectors, [r.assembly for r in train if r.feasible], network=network,
                          validity=validity, robot=robot)
    xv = assembly_vectors(cfg.vectors, [r.assembly for r in val], network=network, validity=validity, robot=robot)
    val_labels = np.array([r.feasible for r in val], dtype=bool)
    info["vector_seconds"] = time.perf_counter() - t
    t = time.perf_counter()
    flow = oc = None
    if cfg.method in ("flow", "joint"):
        select = None
        if cfg.threshold_rule == "mixed":
            def select(f):
                return roc_auc(val_labels.astype(int), f.log_likelihood(xv))
        flow, info["flow"] = fit_flow(xt, xv[val_labels], cfg.flow, seed=seed, select=select)
    else:
        oc = fit_ocsvm(xt, cfg.ocsvm.nu)
        info["ocsvm"] = {"support_vectors": int(oc.support.shape[0])}
    info["fit_seconds"] = time.perf_counter() - t
    return flow, oc


def _joint_scale(scorer: FeasibilityScorer, train: list, info: dict) -> dict:
    """The ``"joint"`` scale: both scores' median and IQR on the feasible training records (the val records
    stay for the threshold)."""
    from agents.feasibility.score_functions import VectorScore, joint_scale

    t = time.perf_counter()
    feas = [r.assembly for r in train if r.feasible]
    scale = joint_scale(scorer.set_size_function(), VectorScore(scorer.vectors, scorer.flow.log_likelihood), feas)
    info["joint_scale"] = {"records": len(feas), "seconds": time.perf_counter() - t, **scale}
    return scale


def _set_threshold(scorer: FeasibilityScorer, val_scores: np.ndarray, val_labels: np.ndarray) -> None:
    """Set ``scorer.threshold`` by the config's rule from the validation scores, and record how."""
    cfg = scorer.config
    if cfg.threshold_rule == "quantile":
        threshold = quantile_threshold(val_scores[val_labels], cfg.keep_rate)
    else:
        threshold = balanced_threshold(val_scores, val_labels)
    scorer.threshold = threshold
    scorer.threshold_info = {"rule": cfg.threshold_rule, "keep_rate": cfg.keep_rate,
                             "validation": rates(val_scores, val_labels, threshold)}
    if (~val_labels).any():
        scorer.threshold_info["validation_roc_auc"] = roc_auc(val_labels.astype(int), val_scores)


def _check_records(records) -> list:
    """``records`` as a list, each item checked to be an expert record (one line naming the first that is not)."""
    from asp_gym.assembly import Assembly
    from asp_gym.assembly3d import Assembly3D

    try:
        recs = list(records)
    except TypeError:
        raise TypeError(f"fit_feasibility: records is a {type(records).__name__}; expected expert records (what "
                        "experts.load_dataset returns) or a dataset path") from None
    for i, r in enumerate(recs):
        if not isinstance(getattr(r, "assembly", None), (Assembly, Assembly3D)) or not hasattr(r, "feasible"):
            raise TypeError(f"fit_feasibility: records[{i}] is a {type(r).__name__}; expected an expert record with "
                            ".assembly, .feasible, .table and .solution (what experts.load_dataset returns), or "
                            "pass a dataset path")
    return recs


def hold_out(records, fraction: float = 0.2, *, seed: int = 0, infeasible: bool = False) -> tuple[list, list]:
    """``(fit, held)``: the records split as :func:`fit_feasibility` splits them when it is given no
    validation records (seeded; ``fraction`` of the feasible records held out, and of the infeasible ones
    when ``infeasible``). Train the models you pass as ``policy=`` on ``fit`` only and pass
    ``val_records=held``, so that the threshold comes from records no model was fitted on.

    :param records: expert records.
    :param fraction: the share held out, in (0, 1).
    :param seed: seeds the split.
    :param infeasible: hold out infeasible records too (the ``"mixed"`` threshold rule needs them).
    """
    from asp_gym.checks import check_float

    check_float("hold_out.fraction", fraction, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    return _split(list(records), fraction, infeasible, np.random.default_rng(seed))


def _split(recs: list, val_fraction: float, with_infeasible: bool, rng: np.random.Generator) -> tuple[list, list]:
    """Hold out ``val_fraction`` of the feasible records (and of the infeasible ones when they are needed
    for validation); the rest trains."""
    train, val = [], []
    for cls in (True, False):
        idx = [i for i, r in enumerate(recs) if bool(r.feasible) is cls]
        rng.shuffle(idx)
        k = int(round(val_fraction * len(idx))) if (cls or with_infeasible) else 0
        if cls and len(idx) >= 2:
            k = min(max(k, 1), len(idx) - 1)
        val += [recs[i] for i in idx[:k]]
        train += [recs[i] for i in idx[k:]]
    return train, val


def _components(cfg: FeasibilityConfig, policy, train: list, robot, seed: int, progress: bool, info: dict):
    """The network and validity model the method needs: the policy's, or trained on ``train``."""
    from agents.train import TrainConfig, train_bc
    from agents.validity_model import fit_validity_model
    from agents.validity_model3d import fit_validity_model3d

    network = validity = None
    if cfg.uses_network:
        if policy is not None:
            network = policy.model
            info["network"] = "given"
        else:
            t = time.perf_counter()
            tc = TrainConfig(epochs=cfg.bc_epochs, seed=seed, binary=cfg.set_size.binary, progress=progress,
                             num_threads=cfg.num_threads)
            bc = train_bc(train, network=cfg.network, train=tc, validity=False, robot=robot)
            network = bc.model
            info["network"] = {"variant": cfg.network, "binary": cfg.set_size.binary, "epochs": cfg.bc_epochs,
                               "seconds": time.perf_counter() - t}
    if cfg.uses_validity_model:
        if policy is not None and policy.validity is not None:
            validity = policy.validity
            info["validity_model"] = "given"
        else:
            t = time.perf_counter()
            feas = [r for r in train if r.feasible]
            if _records_level(feas) == "frames3d":
                validity = fit_validity_model3d(feas, _validity_config3d(cfg.validity_model), seed=seed, robot=robot,
                                                num_threads=cfg.num_threads, progress=progress)
            else:
                validity = fit_validity_model(feas, cfg.validity_model, seed=seed, robot=robot,
                                              num_threads=cfg.num_threads, progress=progress)
            info["validity_model"] = {"records": len(feas), "seconds": time.perf_counter() - t}
    return network, validity


def _validity_config3d(flat: ValidityModelConfig) -> ValidityModel3DConfig:
    """The 3D validity model's config of a ``FeasibilityConfig.validity_model``: the fields the two configs share
    (sizes, training, units) taken from it, the others (``set_terms="rule"``, the stability network) at the
    3D defaults; ``max_opening_mm`` is the flat model's only."""
    shared = {f.name: getattr(flat, f.name) for f in dataclasses.fields(ValidityModelConfig)
              if f.name in ValidityModel3DConfig.__dataclass_fields__}
    return ValidityModel3DConfig(**shared)

