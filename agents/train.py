"""Behaviour cloning of the exact expert (thesis Sec. 4.3, "Prediction Head and Loss Function").

Loss per batch (means over the real part nodes of the batch; the thesis writes sums)::

    L = BCE(y, y_hat) + reg_weight * mean(assembled_flag * y)          reg_weight = delta = 0.3

with ``y`` the predicted probabilities and ``y_hat`` the multi-hot expert targets. Adam, batches of about
256 states (Table 4.1); the thesis trains 33 epochs at a constant rate of 0.002182, the default budget is 4
epochs under a one-cycle schedule peaking at 0.005 (:class:`~agents.train_config.TrainConfig` says what that
costs the network). A seeded fraction of the *assemblies* is held out for validation; training stops early
when the validation loss has not improved for ``patience`` epochs and the best weights are kept.
"""

from __future__ import annotations

import copy
import math
import os
import time
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from agents.graph_data import DenseBatch
from agents.model import GraphAssemblyNetwork, NetworkConfig, network_config
from agents.runtime import torch_threads
from agents.samples import StateDataset, build_samples
from agents.search import SearchConfig
from agents.train_config import TrainConfig
from agents.validity_model import ValidityModelConfig, fit_validity_model
from agents.validity_model3d import ValidityModel3DConfig, fit_validity_model3d
from asp_gym.overrides import with_changes

__all__ = ["TrainConfig", "train_bc", "dataset_level", "train_network", "bc_loss", "split_assemblies", "evaluate_loss",
           "make_optimizer", "learning_rate"]


def bc_loss(logits: torch.Tensor, batch: DenseBatch, reg_weight: float = 0.3) -> tuple[torch.Tensor, dict]:
    """Thesis loss (Eq. 4.8-4.9) on a dense batch; returns ``(loss, {"bce": ..., "reg": ...})``."""
    mask = batch.part_mask
    if batch.target is None:
        raise ValueError("bc_loss: the batch has no targets")
    lg = logits[mask]
    y = batch.target[mask]
    bce = F.binary_cross_entropy_with_logits(lg, y)
    reg = (batch.flags[mask] * torch.sigmoid(lg)).mean()
    loss = bce + reg_weight * reg
    return loss, {"bce": float(bce.detach()), "reg": float(reg.detach())}


@torch.inference_mode()
def evaluate_loss(model: GraphAssemblyNetwork, data: StateDataset, batch_size: int = 512,
                  reg_weight: float = 0.3, seed: int = 0) -> float:
    """Mean loss (per part node) of ``model`` over ``data`` in eval mode."""
    was = model.training
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    total, count = 0.0, 0
    try:
        for b in data.batches(batch_size, features=model.config.features, generator=gen):
            loss, _ = bc_loss(model.forward_dense(b), b, reg_weight)
            k = int(b.part_mask.sum())
            total += float(loss) * k
            count += k
    finally:
        model.train(was)
    return total / max(count, 1)


def make_optimizer(model: torch.nn.Module, train: TrainConfig) -> torch.optim.Optimizer:
    """The optimiser of behaviour cloning: Adam with ``train.lr``."""
    return torch.optim.Adam(model.parameters(), lr=train.lr)


def split_assemblies(data: StateDataset, val_fraction: float, seed: int) -> tuple[StateDataset, StateDataset | None]:
    """Seeded split by assembly (stratified by size) into (train, validation)."""
    if val_fraction <= 0 or data.num_assemblies < 2:
        return data, None
    rng = np.random.default_rng(seed)
    val_ids: list[int] = []
    for n in np.unique(data.num_parts):
        ids = np.flatnonzero(data.num_parts == n)
        rng.shuffle(ids)
        k = int(round(val_fraction * len(ids)))
        val_ids.extend(int(i) for i in ids[:k])
    if not val_ids:
        val_ids = [int(rng.integers(data.num_assemblies))]
    if len(val_ids) >= data.num_assemblies:
        val_ids = val_ids[:-1]
    train_ids = sorted(set(range(data.num_assemblies)) - set(val_ids))
    return data.subset(train_ids), data.subset(val_ids)


def _as_samples(dataset, tc: TrainConfig, robot) -> StateDataset:
    if isinstance(dataset, StateDataset):
        return dataset
    return build_samples(dataset, binary=tc.binary, max_states_per_assembly=tc.max_states_per_assembly,
                         seed=tc.seed, robot=robot, progress=tc.progress)


def train_network(
    samples: StateDataset,
    network: NetworkConfig,
    train: TrainConfig,
    val_samples: StateDataset | None = None,
) -> tuple[GraphAssemblyNetwork, dict[str, Any]]:
    """Train a fresh network on prepared samples; returns ``(model in eval mode, info)`` with the per-epoch
    history. Everything random is seeded by ``train.seed``; the global torch RNG is left as it was."""
    tc = train
    with torch_threads(tc.num_threads), torch.random.fork_rng(devices=[]):
        torch.manual_seed(tc.seed)  # weight init and dropout, inside the fork only
        return _train(samples, network, tc, val_samples)


def learning_rate(train: TrainConfig, progress: float) -> float:
    """The learning rate of ``train.lr_schedule`` after the fraction ``progress`` (in [0, 1]) of the training
    states of the ``train.epochs`` budget (see :class:`TrainConfig`)."""
    if train.lr_schedule == "constant":
        return train.lr
    warm = 0.3
    low, final = train.lr / 25.0, train.lr / 25e4
    if progress < warm:
        return low + (train.lr - low) * progress / warm
    t = min(1.0, (progress - warm) / (1.0 - warm))
    return final + (train.lr - final) * 0.5 * (1.0 + math.cos(math.pi * t))


def _train_epoch(model: GraphAssemblyNetwork, opt: torch.optim.Optimizer, train_s: StateDataset, tc: TrainConfig,
                 epoch: int, streams: tuple[np.random.Generator, torch.Generator], bar) -> dict[str, float]:
    """One pass over ``train_s`` (seeded shuffle); the epoch's history row."""
    model.train()
    te = time.perf_counter()
    tot, cnt, bce_s, reg_s, seen = 0.0, 0, 0.0, 0.0, 0
    budget = tc.epochs * len(train_s)
    for b in train_s.batches(tc.batch_size, shuffle=True, rng=streams[0], features=model.config.features,
                             generator=streams[1]):
        if tc.lr_schedule != "constant":
            lr = learning_rate(tc, (epoch * len(train_s) + seen) / budget)
            for group in opt.param_groups:
                group["lr"] = lr
        loss, parts = bc_loss(model.forward_dense(b), b, tc.reg_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        k = int(b.part_mask.sum())
        tot += float(loss.detach()) * k
        bce_s += parts["bce"] * k
        reg_s += parts["reg"] * k
        cnt += k
        seen += b.num_states
        if bar is not None:
            bar.update(b.num_states)
    return {"epoch": epoch + 1, "train_loss": tot / max(cnt, 1), "train_bce": bce_s / max(cnt, 1),
            "train_reg": reg_s / max(cnt, 1), "epoch_seconds": time.perf_counter() - te}


def _train(samples: StateDataset, model_config: NetworkConfig, tc: TrainConfig,
           val_samples: StateDataset | None) -> tuple[GraphAssemblyNetwork, dict[str, Any]]:
    rng = np.random.default_rng(tc.seed)
    gen = torch.Generator().manual_seed(tc.seed)
    if val_samples is None:
        train_s, val_s = split_assemblies(samples, tc.val_fraction, tc.seed)
    else:
        train_s, val_s = samples, val_samples
    if len(train_s) == 0:
        raise ValueError("train_bc: no training samples (is the dataset empty or all infeasible?)")
    model = GraphAssemblyNetwork(model_config)
    opt = make_optimizer(model, tc)
    history: list[dict[str, float]] = []
    best_val, best_state, best_epoch, bad = math.inf, None, -1, 0
    t0 = time.perf_counter()
    bar = None
    if tc.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=tc.epochs * len(train_s), desc="train_bc", unit="state", unit_scale=True, leave=False,
                   dynamic_ncols=True)
    stopped = "epochs"
    try:
        for epoch in range(tc.epochs):
            row = _train_epoch(model, opt, train_s, tc, epoch, (rng, gen), bar)
            if val_s is not None and len(val_s):
                v = evaluate_loss(model, val_s, reg_weight=tc.reg_weight, seed=tc.seed)
                row["val_loss"] = v
                if v < best_val:
                    best_val, best_epoch, bad = v, epoch + 1, 0
                    best_state = copy.deepcopy(model.state_dict())
                else:
                    bad += 1
            history.append(row)
            if bar is not None:
                bar.set_postfix({"epoch": f"{epoch + 1}/{tc.epochs}",
                                 **{k: f"{row[k]:.4f}" for k in ("train_loss", "val_loss") if k in row}})
            if tc.patience is not None and val_s is not None and bad >= tc.patience:
                stopped = "early_stopping"
                break
    finally:
        if bar is not None:
            bar.close()
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    info = {
        "history": history,
        "best_epoch": best_epoch if best_state is not None else len(history),
        "best_val_loss": best_val if best_state is not None else None,
        "stopped": stopped,
        "train_seconds": time.perf_counter() - t0,
        "num_train_samples": len(train_s),
        "num_train_assemblies": train_s.num_assemblies,
        "num_val_samples": len(val_s) if val_s is not None else 0,
        "train_config": tc.to_dict(),
    }
    return model, info


def dataset_level(dataset) -> str:
    """The level of a dataset: its first record's ``assembly.level`` (``"flat"`` for an empty dataset or a flat
    :class:`~asp_gym.assembly.Assembly`), or a :class:`~agents.samples.StateDataset`'s graphs' level."""
    if isinstance(dataset, StateDataset):
        return dataset.assemblies[0].level if dataset.assemblies else "flat"
    for rec in dataset:
        return getattr(rec.assembly, "level", "flat")
    return "flat"


def _level_network(network: NetworkConfig | str, level: str) -> NetworkConfig:
    """The network configuration for the dataset's level: a variant name gets the level's graph inputs; a
    :class:`NetworkConfig` must read that level already."""
    if isinstance(network, str):
        return network_config(network, features={"level": level}) if level != "flat" else network_config(network)
    if not isinstance(network, NetworkConfig):
        raise TypeError(f"train_bc: network must be a NetworkConfig or a variant name, got {type(network).__name__}")
    if network.features.level != level:
        raise ValueError(f"train_bc: the network reads {network.features.level!r} graphs, the dataset is {level!r}; "
                         f"set features=FeatureConfig(level={level!r}, ...) or pass a variant name")
    return network


def _validity_config(validity, level: str) -> ValidityModelConfig | ValidityModel3DConfig | None:
    """The validity model's configuration for the dataset's level (None: no validity model). The default (None)
    is True on both levels (the best planner measured on each; benchmarks/README.md); True takes the level's
    model with its defaults."""
    if validity is None:
        validity = True
    if validity is True:
        return ValidityModel3DConfig() if level == "frames3d" else ValidityModelConfig()
    if not validity:
        return None
    want = ValidityModel3DConfig if level == "frames3d" else ValidityModelConfig
    if not isinstance(validity, want):
        raise ValueError(f"train_bc: validity={type(validity).__name__}(...) is for another level; the dataset is "
                         f"{level!r}, pass validity=True or a {want.__name__}")
    return validity


def train_bc(
    dataset,
    *,
    network: NetworkConfig | str = "relational",
    train: TrainConfig | None = None,
    validity: ValidityModelConfig | bool | None = None,
    search: SearchConfig | None = None,
    robot=None,
    val_dataset=None,
    **changes: Any,
):
    """Train a :class:`~agents.bc_policy.BCPolicy` by behaviour cloning of the expert.

    With no options this returns the best planner measured (benchmarks/README.md): the ``"relational"``
    network and a learned validity model, planning with the validity model (``head="validity"``). The
    thesis's reproduction is ``train_bc(data, network="thesis", validity=False)`` (with the thesis's budget).

    The level comes from the records' ``assembly.level``. On ``"frames3d"`` the network reads the 3D graph
    (:mod:`agents.graph_data3d`) and the default validity model is the 3D one
    (:class:`~agents.validity_model3d.ValidityModel3D`: learned reach and blocking facts composed with the
    level's stability rule from the geometry and its hold budget, ``set_terms="rule"``: the best planner measured on
    held-out 3D folds, ``benchmarks/results/sequence_prediction_frames3d.json``; ``set_terms="learned"`` learns
    the stability rule too); ``validity=False`` plans with the network's own head.

    :param dataset: what :func:`experts.load_dataset` returns (or a split of it, or any sequence of
        records with ``.assembly``, ``.feasible``, ``.solution``), a dataset path, or a prepared
        :class:`~agents.samples.StateDataset` (then ``validity=False``).
    :param network: a :class:`~agents.model.NetworkConfig` or a variant name of
        :func:`~agents.model.network_config` (``"relational"``, ``"thesis"``).
    :param train: training options (:class:`TrainConfig`; default: its defaults, or :meth:`TrainConfig.thesis`
        for ``network="thesis"``).
    :param validity: fit a learned validity model to the records' validity tables (True: the level's model
        with its defaults, :class:`~agents.validity_model.ValidityModel` on the flat level,
        :class:`~agents.validity_model3d.ValidityModel3D` on ``"frames3d"``; a config of the level's model; or
        False; None: the default, True on both levels). Not in the thesis.
    :param search: the policy's planner settings (:class:`~agents.search.SearchConfig`; default: the best
        head available with its default threshold).
    :param robot: the robot of the data (default: ``dataset.robot``, which
        :func:`experts.load_dataset` datasets record; else the default robot).
    :param val_dataset: optional explicit validation records (else ``train.val_fraction`` of ``dataset``).
    :param changes: fields of ``train`` to replace (:func:`asp_gym.with_changes`), e.g. ``epochs=5``,
        ``seed=1`` (``seed`` seeds the validity model too).
    :return: the trained policy; ``policy.train_info`` holds the history and timings.
    :raises ValueError: for an unknown variant or change, an empty dataset, ``validity`` with a
        ``StateDataset``, a validity config of another level, or a ``NetworkConfig`` of another level than the
        dataset's.
    """
    from agents.bc_policy import BCPolicy

    base = train or (TrainConfig.thesis() if network == "thesis" else TrainConfig())
    tc = with_changes(base, changes, where="train_bc")
    if isinstance(dataset, (str, os.PathLike)):
        import experts

        dataset = experts.load_dataset(dataset)
    level = dataset_level(dataset)
    nc = _level_network(network, level)
    vc = _validity_config(validity, level)
    if vc is not None and isinstance(dataset, StateDataset):
        raise ValueError("train_bc: a learned validity model needs the dataset records (their validity tables), "
                         "not a StateDataset; pass the records or validity=False")
    if robot is None:
        robot = getattr(dataset, "robot", None)
    t0 = time.perf_counter()
    samples = _as_samples(dataset, tc, robot)
    if robot is None:
        robot = samples.robot
    val = _as_samples(val_dataset, tc, robot) if val_dataset is not None else None
    prep = time.perf_counter() - t0
    model, info = train_network(samples, nc, tc, val)
    info["prepare_seconds"] = prep
    info["network_config"] = nc.to_dict()
    info["variant"] = nc.variant
    vm = None
    if vc is not None:
        fit = fit_validity_model3d if level == "frames3d" else fit_validity_model
        vm = fit(dataset, vc, seed=tc.seed, robot=robot, num_threads=tc.num_threads, progress=tc.progress)
        info["validity_model"] = vm.train_info
    info["wall_seconds"] = time.perf_counter() - t0
    return BCPolicy(model, validity=vm, search=search, robot=robot, train_info=info)
