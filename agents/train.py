"""Behaviour cloning of the exact expert (thesis Sec. 4.3, "Prediction Head and Loss Function").

Loss per batch (means over the real part nodes of the batch; the thesis writes sums)::

    L = BCE(y, y_hat) + reg_weight * mean(assembled_flag * y)          reg_weight = delta = 0.3

with ``y`` the predicted probabilities and ``y_hat`` the multi-hot expert targets. Adam (lr 0.002182),
batches of about 256 states, 33 epochs by default (Table 4.1). A seeded fraction of the *assemblies* is
held out for validation; training stops early when the validation loss has not improved for
``patience`` epochs and the best weights are kept.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from agents.graph_data import DenseBatch, FeatureConfig, StateDataset, build_samples
from agents.model import GANConfig, GraphAssemblyNetwork, make_config

__all__ = ["TrainConfig", "train_bc", "train_model", "bc_loss", "split_assemblies", "evaluate_loss"]


@dataclass(frozen=True)
class TrainConfig:
    """Training options (defaults: thesis Table 4.1 where it gives one).

    :param epochs: maximum number of epochs (33).
    :param batch_size: states per batch (256); batches are made of whole assemblies.
    :param lr: Adam learning rate (0.002182).
    :param lr_schedule: ``"constant"`` (thesis) or ``"cosine"`` (decay to 0 over ``epochs``).
    :param reg_weight: weight delta of the already-placed regulariser (0.3).
    :param weight_decay: Adam weight decay (0).
    :param val_fraction: fraction of assemblies held out for validation (0.1; 0 disables validation and
        early stopping).
    :param patience: epochs without validation improvement before stopping (None: never stop early).
    :param min_delta: improvement of the validation loss that counts.
    :param seed: seeds weight init, the split, shuffling and stochastic features.
    :param binary: include infeasible assemblies (initial state, all-zero target; thesis Sec. 5.4.4 (a)).
    :param max_states_per_assembly: optional cap of samples per assembly (subsampled, seeded).
    :param negatives: ``"none"`` (thesis) or ``"successors"`` (also train on states one wrong move off the
        expert tree with all-zero targets; see :func:`agents.graph_data.build_samples`).
    :param negative_ratio: at most this many such states per expert state.
    :param num_threads: torch intra-op threads during training (None: leave torch's setting).
    :param progress: show a tqdm progress bar (on stderr).
    :param max_seconds: optional wall-clock limit [s]; training stops after the epoch that crosses it.
    """

    epochs: int = 33
    batch_size: int = 256
    lr: float = 0.002182
    lr_schedule: str = "constant"
    reg_weight: float = 0.3
    weight_decay: float = 0.0
    val_fraction: float = 0.1
    patience: int | None = 5
    min_delta: float = 0.0
    seed: int = 0
    binary: bool = False
    max_states_per_assembly: int | None = None
    negatives: str = "none"
    negative_ratio: float = 1.0
    num_threads: int | None = None
    progress: bool = True
    max_seconds: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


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


@torch.no_grad()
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


def _split_options(options: dict[str, Any]) -> tuple[dict, dict, dict]:
    tkeys = {f.name for f in fields(TrainConfig)}
    mkeys = {f.name for f in fields(GANConfig)} - {"features"}
    fkeys = {f.name for f in fields(FeatureConfig)}
    t, m, f = {}, {}, {}
    for k, v in options.items():
        if k in tkeys:
            t[k] = v
        elif k in mkeys:
            m[k] = v
        elif k in fkeys:
            f[k] = v
        else:
            raise TypeError(
                f"train_bc: unknown option {k!r} (TrainConfig: {sorted(tkeys)}; GANConfig: {sorted(mkeys)}; "
                f"FeatureConfig: {sorted(fkeys)})"
            )
    return t, m, f


def _as_samples(dataset, tc: TrainConfig) -> StateDataset:
    if isinstance(dataset, StateDataset):
        return dataset
    if isinstance(dataset, (str, os.PathLike)):
        import experts

        dataset = experts.load_dataset(dataset)
    return build_samples(dataset, binary=tc.binary, max_states_per_assembly=tc.max_states_per_assembly,
                         seed=tc.seed, negatives=tc.negatives,
                         negative_ratio=tc.negative_ratio)


def train_model(
    samples: StateDataset,
    model_config: GANConfig,
    train_config: TrainConfig,
    val_samples: StateDataset | None = None,
) -> tuple[GraphAssemblyNetwork, dict[str, Any]]:
    """Train a fresh network; returns ``(model in eval mode, info)`` with the per-epoch history."""
    tc = train_config
    if tc.num_threads is not None:
        torch.set_num_threads(int(tc.num_threads))
    torch.manual_seed(tc.seed)
    rng = np.random.default_rng(tc.seed)
    gen = torch.Generator().manual_seed(tc.seed)
    if val_samples is None:
        train_s, val_s = split_assemblies(samples, tc.val_fraction, tc.seed)
    else:
        train_s, val_s = samples, val_samples
    if len(train_s) == 0:
        raise ValueError("train_bc: no training samples (is the dataset empty or all infeasible?)")
    model = GraphAssemblyNetwork(model_config)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    if tc.lr_schedule not in ("constant", "cosine"):
        raise ValueError(f"lr_schedule={tc.lr_schedule!r} is not one of ('constant', 'cosine')")
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(tc.epochs, 1)) if tc.lr_schedule == "cosine" else None
    history: list[dict[str, float]] = []
    best_val, best_state, best_epoch, bad = math.inf, None, -1, 0
    t0 = time.perf_counter()
    bar = None
    if tc.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=tc.epochs, desc="train_bc", unit="epoch", leave=False)
    stopped = "epochs"
    try:
        for epoch in range(tc.epochs):
            model.train()
            te = time.perf_counter()
            tot, cnt, bce_s, reg_s = 0.0, 0, 0.0, 0.0
            for b in train_s.batches(tc.batch_size, shuffle=True, rng=rng, features=model_config.features,
                                     generator=gen):
                loss, parts = bc_loss(model.forward_dense(b), b, tc.reg_weight)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                k = int(b.part_mask.sum())
                tot += float(loss.detach()) * k
                bce_s += parts["bce"] * k
                reg_s += parts["reg"] * k
                cnt += k
            if sched is not None:
                sched.step()
            row = {"epoch": epoch + 1, "train_loss": tot / max(cnt, 1), "train_bce": bce_s / max(cnt, 1),
                   "train_reg": reg_s / max(cnt, 1), "epoch_seconds": time.perf_counter() - te}
            if val_s is not None and len(val_s):
                v = evaluate_loss(model, val_s, reg_weight=tc.reg_weight, seed=tc.seed)
                row["val_loss"] = v
                if v < best_val - tc.min_delta:
                    best_val, best_epoch, bad = v, epoch + 1, 0
                    best_state = copy.deepcopy(model.state_dict())
                else:
                    bad += 1
            history.append(row)
            if bar is not None:
                bar.update(1)
                bar.set_postfix({k: f"{row[k]:.4f}" for k in ("train_loss", "val_loss") if k in row})
            if tc.patience is not None and val_s is not None and bad >= tc.patience:
                stopped = "early_stopping"
                break
            if tc.max_seconds is not None and time.perf_counter() - t0 > tc.max_seconds:
                stopped = "max_seconds"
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


def train_bc(dataset, *, epochs: int = 33, seed: int = 0, val_dataset=None, validity: bool = False,
             validity_epochs: int = 10, validity_min_steps: int = 4000, **options):
    """Train a :class:`~agents.planner.BCPolicy` by behaviour cloning of the expert.

    :param dataset: what :func:`experts.load_dataset` returns (any sequence of records with
        ``.assembly``, ``.feasible``, ``.solution``), a dataset path, or a prepared
        :class:`~agents.graph_data.StateDataset`.
    :param epochs: maximum number of epochs (thesis: 33).
    :param seed: seed of everything random in training.
    :param val_dataset: optional explicit validation records (else ``val_fraction`` of ``dataset``).
    :param validity: also fit a :class:`~agents.validity_model.ValidityModel` to the records' validity
        tables (not in the thesis); the policy then plans with it (``head="valid"``, see :class:`BCPolicy`).
    :param validity_epochs: its epochs (at least ``validity_min_steps`` optimiser steps).
    :param options: any :class:`TrainConfig` field (``batch_size``, ``lr``, ``patience``, ``binary``,
        ``progress``, ...), :class:`~agents.model.GANConfig` field (``variant``, ``hidden_channels``,
        ``surface_blocks``, ...) or :class:`~agents.graph_data.FeatureConfig` field (``pe_mode``, ...);
        see :func:`agents.model.make_config` for the feature defaults of ``variant="improved"``.
    :return: the trained policy; ``policy.train_info`` holds the history and timings.
    """
    from agents.planner import BCPolicy

    t_opts, m_opts, f_opts = _split_options(options)
    tc = TrainConfig(epochs=epochs, seed=seed, **t_opts)
    if isinstance(dataset, (str, os.PathLike)):
        import experts

        dataset = experts.load_dataset(dataset)
    if validity and isinstance(dataset, StateDataset):
        raise ValueError("train_bc(validity=True) needs the dataset records (their validity tables), "
                         "not a StateDataset")
    mc = make_config(**m_opts, **f_opts)
    t0 = time.perf_counter()
    samples = _as_samples(dataset, tc)
    val = None
    if val_dataset is not None:
        val = _as_samples(val_dataset, tc)
    prep = time.perf_counter() - t0
    model, info = train_model(samples, mc, tc, val)
    info["prepare_seconds"] = prep
    vm = None
    if validity:
        from agents.validity_model import fit_validity_model

        vm = fit_validity_model(dataset, epochs=validity_epochs, seed=seed, num_threads=tc.num_threads,
                                min_steps=validity_min_steps,
                                progress=tc.progress)
        info["validity_model"] = vm.train_info
    return BCPolicy(model, train_info=info, validity=vm)


