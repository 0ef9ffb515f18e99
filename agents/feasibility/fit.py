"""``fit_feasibility``: fit any of the feasibility scorers from expert records."""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import Any

import numpy as np

from agents.feasibility.config import FeasibilityConfig, FlowConfig
from agents.feasibility.flow import fit_flow
from agents.feasibility.inputs import assembly_vectors
from agents.feasibility.ocsvm import fit_ocsvm
from agents.feasibility.scorer import FeasibilityScorer
from agents.feasibility.thresholds import balanced_threshold, quantile_threshold, rates
from agents.metrics import roc_auc
from agents.runtime import torch_threads
from agents.validity_model import ValidityModelConfig
from asp_gym.sim.robot import get_robot

__all__ = ["fit_feasibility"]


def fit_feasibility(records, method: str | None = None, *, policy=None, config: FeasibilityConfig | None = None,
                    seed: int = 0, val_records=None, robot=None, progress: bool = True,
                    **changes: Any) -> FeasibilityScorer:
    """Fit a feasibility scorer on expert records (trained on the feasible ones only, unless it is the
    binary set-size baseline).

    With no options this returns the best scorer measured (benchmarks/README.md, feasibility): the learned
    validity model fitted on feasible assemblies, scoring the best sequence its predictions allow, with the
    threshold that keeps 99% of held-out feasible assemblies. The thesis's flow is
    ``fit_feasibility(records, "flow", input="latent", network="thesis")``.

    :param records: what :func:`experts.load_dataset` returns (or a split of it, or any sequence of records
        with ``.assembly``, ``.feasible``, ``.table`` and ``.solution``), or a dataset path.
    :param method: one of :data:`~agents.feasibility.config.METHODS` (shortcut for ``config.method``).
    :param policy: a trained :class:`~agents.BCPolicy` whose network (latent, set-size planner) and validity
        model are reused; when None, what the method needs is trained on ``records``.
    :param config: a :class:`~agents.feasibility.config.FeasibilityConfig` (default: its defaults).
    :param seed: seeds the split, the networks and the flow.
    :param val_records: explicit validation records (else ``config.val_fraction`` of ``records``) for the
        threshold (and the flow's epoch).
    :param robot: the robot of the data (default: ``records.robot``, else the policy's, else the default).
    :param progress: show progress bars on stderr while the network and the validity model train;
        False keeps fitting silent.
    :param changes: replace fields of ``config``, e.g. ``input="latent"``, ``keep_rate=0.98``,
        ``flow=FlowConfig(num_layers=8)``.
    :raises TypeError: when ``records`` is not a sequence of expert records.
    :raises ValueError: for an unknown method or option, no feasible records, the binary baseline without
        infeasible records, the ``"mixed"`` rule without infeasible validation records, or a policy for
        another robot.
    """
    cfg = config or FeasibilityConfig()
    if method is not None:
        changes["method"] = method
    if changes:
        unknown = sorted(set(changes) - set(FeasibilityConfig.__dataclass_fields__))
        if unknown:
            raise ValueError(f"fit_feasibility: unknown option(s) {unknown}; the options are the fields of "
                             f"FeasibilityConfig: {sorted(FeasibilityConfig.__dataclass_fields__)}")
        if isinstance(changes.get("flow"), dict):
            changes["flow"] = FlowConfig(**changes["flow"])
        if isinstance(changes.get("validity_model"), dict):
            changes["validity_model"] = ValidityModelConfig(**changes["validity_model"])
        cfg = replace(cfg, **changes)
    if isinstance(records, (str, os.PathLike)):
        import experts

        records = experts.load_dataset(records)
    if robot is None:
        robot = getattr(records, "robot", None) or (policy.robot if policy is not None else None)
    robot = get_robot(robot)
    if policy is not None:
        policy.check_robot(robot, where="records")
    t0 = time.perf_counter()
    recs = _check_records(records)
    rng = np.random.default_rng(seed)
    if val_records is None:
        train, val = _split(recs, cfg.val_fraction, cfg.threshold_rule == "mixed", rng)
    else:
        train, val = recs, list(val_records)
    train_feas = [r for r in train if r.feasible]
    val_feas = [r for r in val if r.feasible]
    if recs and not any(r.feasible for r in recs):
        raise ValueError(f"fit_feasibility: need feasible records, but all {len(recs)} are infeasible; the scorers "
                         "learn from feasible assemblies: use a dataset with feasible ones (asp-gym generate "
                         "--infeasible-fraction below 1)")
    if not train_feas or not val_feas:
        raise ValueError(f"fit_feasibility: need feasible records to train on and to hold out (got "
                         f"{len(train_feas)} for training, {len(val_feas)} for validation of {len(recs)}); "
                         "pass more records or val_records")
    if cfg.binary and not any(not r.feasible for r in train):
        raise ValueError("fit_feasibility: binary=True needs infeasible records in the training data "
                         "(generate with --infeasible-fraction > 0)")
    if cfg.threshold_rule == "mixed" and all(r.feasible for r in val):
        raise ValueError("fit_feasibility: threshold_rule='mixed' needs infeasible validation records; use "
                         "threshold_rule='quantile' to choose the threshold from feasible records only")
    info: dict[str, Any] = {"train_feasible": len(train_feas), "train_infeasible": len(train) - len(train_feas),
                            "val_feasible": len(val_feas), "val_infeasible": len(val) - len(val_feas),
                            "seed": int(seed)}
    with torch_threads(cfg.num_threads):
        network, validity = _components(cfg, policy, train, robot, seed, progress, info)
        flow = oc = None
        val_assemblies = [r.assembly for r in val]
        val_labels = np.array([r.feasible for r in val], dtype=bool)
        if cfg.method in ("flow", "ocsvm"):
            t1 = time.perf_counter()
            xt = assembly_vectors(cfg.input, [r.assembly for r in train_feas], network=network, validity=validity,
                                  robot=robot)
            xv_all = assembly_vectors(cfg.input, val_assemblies, network=network, validity=validity, robot=robot)
            info["vector_seconds"] = time.perf_counter() - t1
            t1 = time.perf_counter()
            if cfg.method == "flow":
                select = None
                if cfg.threshold_rule == "mixed":
                    def select(f):
                        return roc_auc(val_labels.astype(int), f.log_likelihood(xv_all))
                flow, finfo = fit_flow(xt, xv_all[val_labels], cfg.flow, seed=seed, select=select)
                info["flow"] = finfo
            else:
                oc = fit_ocsvm(xt, cfg.ocsvm_nu)
                info["ocsvm"] = {"support_vectors": int(oc.support.shape[0])}
            info["fit_seconds"] = time.perf_counter() - t1
        scorer = FeasibilityScorer(cfg, 0.0, network=network, validity=validity, flow=flow, ocsvm=oc, robot=robot)
        val_scores = scorer.scores(val_assemblies)
    if cfg.threshold_rule == "quantile":
        threshold = quantile_threshold(val_scores[val_labels], cfg.keep_rate)
    else:
        threshold = balanced_threshold(val_scores, val_labels)
    scorer.threshold = threshold
    scorer.threshold_info = {"rule": cfg.threshold_rule, "keep_rate": cfg.keep_rate,
                             "validation": rates(val_scores, val_labels, threshold)}
    if (~val_labels).any():
        scorer.threshold_info["validation_roc_auc"] = roc_auc(val_labels.astype(int), val_scores)
    info["wall_seconds"] = time.perf_counter() - t0
    scorer.train_info = info
    return scorer


def _check_records(records) -> list:
    """``records`` as a list, each item checked to be an expert record (one line naming the first that is not)."""
    from asp_gym.assembly import Assembly

    try:
        recs = list(records)
    except TypeError:
        raise TypeError(f"fit_feasibility: records is a {type(records).__name__}; expected expert records (what "
                        "experts.load_dataset returns) or a dataset path") from None
    for i, r in enumerate(recs):
        if not isinstance(getattr(r, "assembly", None), Assembly) or not hasattr(r, "feasible"):
            raise TypeError(f"fit_feasibility: records[{i}] is a {type(r).__name__}; expected an expert record with "
                            ".assembly, .feasible, .table and .solution (what experts.load_dataset returns), or "
                            "pass a dataset path")
    return recs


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

    network = validity = None
    if cfg.uses_network:
        if policy is not None:
            network = policy.model
            info["network"] = "given"
        else:
            t = time.perf_counter()
            tc = TrainConfig(epochs=cfg.bc_epochs, seed=seed, binary=cfg.binary, progress=progress,
                             num_threads=cfg.num_threads)
            bc = train_bc(train, network=cfg.network, train=tc, validity=False, robot=robot)
            network = bc.model
            info["network"] = {"variant": cfg.network, "binary": cfg.binary, "epochs": cfg.bc_epochs,
                               "seconds": time.perf_counter() - t}
    if cfg.uses_validity_model:
        if policy is not None and policy.validity is not None:
            validity = policy.validity
            info["validity_model"] = "given"
        else:
            t = time.perf_counter()
            feas = [r for r in train if r.feasible]
            validity = fit_validity_model(feas, cfg.validity_model, seed=seed, robot=robot,
                                          num_threads=cfg.num_threads, progress=progress)
            info["validity_model"] = {"records": len(feas), "seconds": time.perf_counter() - t}
    return network, validity

