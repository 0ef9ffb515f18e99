"""The learned validity model of the 3D level (``frames3d``): the pairwise facts learned from poses, composed
with the set-dependent rule of the level.

Not in the thesis. Validity on this level (:class:`asp_gym.core3d.FramesValidityTable`) is::

    valid(a, S) = a not in S and (grounded[a] or neighbours[a] & S)
                  and exists k: reachable[a, k] and (blocked_by[a, k] & S) == 0
                                and (holder_blocked[a, k] & holder_parts(S)) == 0
                  and num_held(S | a) <= hold_budget and (S | a != full or num_held(S | a) == 0)

Three MLPs learn the per-(part, grasp) and per-(part, grasp, other part) facts from the validity tables of a
dataset (inputs: :mod:`agents.validity_features3d`): ``p_reach[a, k]``, ``p_block[a, k, j]`` (part ``j``
touches the motion) and ``p_hold[a, k, h]`` (the holder gripping ``h`` touches it). They are composed for any
state as on the flat level::

    p_free[a, k | S] = p_reach[a, k] * prod_{j in S} (1 - p_block[a, k, j]) * prod_{h in H(S)} (1 - p_hold[a, k, h])
    p_valid(a | S)   = supported(a, S) * stands(a, S) * (1 - prod_k (1 - p_free[a, k | S]))

What each variant is GIVEN besides the learned facts (:attr:`ValidityModel3DConfig.set_terms`):

* ``"rule"`` (default): the level's analytic stability rule (:mod:`asp_gym.stability`, computed from the
  assembly's geometry, no simulator) gives the holders ``H(S)`` and ``stands(a, S)`` (the hold budget and the
  finished frame standing alone); the hold budget is the level's documented constraint, read from the training
  tables (:attr:`ValidityModel3D.hold_budget`);
* ``"learned"``: the same terms from a learned stability rule (:mod:`agents.stability_model3d`: which placed
  parts are held, learned from the tables' states as a function of the placed set; given: clusters from the
  bolted geometry, the holder rule and the hold budget), fitted with the model;
* ``"none"``: the pairwise learned validity model: ``H(S)`` empty and ``stands = 1`` (what the flat model
  composes; it cannot represent stability, the budget or holders).

Both read the contact facts (``supported``: grounded, or a placed neighbour) exactly from the geometry, as the
flat model does. No simulator runs at planning time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from agents.robot_plain import robot_from_plain, robot_to_plain
from agents.runtime import torch_threads
from agents.size_guard import check_model_size, mlp_size
from agents.stability_model3d import LearnedHoldState, StabilityNet, fit_stability_net
from agents.validity_features3d import PAIR_DIM, REACH_DIM, GraspFeatures3D, grasp_features3d
from asp_gym.assembly3d import Assembly3D
from asp_gym.checks import check_float, check_int
from asp_gym.core3d import FramesValidityTable
from asp_gym.sim.robot import RobotSpec, get_robot
from asp_gym.stability import stability_facts

__all__ = ["ValidityModel3DConfig", "ValidityModel3D", "fit_validity_model3d", "SET_TERMS"]

SET_TERMS = ("rule", "learned", "none")
"""Choices of :attr:`ValidityModel3DConfig.set_terms` (the module docstring)."""


@dataclass(frozen=True)
class ValidityModel3DConfig:
    """The three MLPs (reach, block, hold), the set-dependent terms and training.

    :param hidden: width of the hidden layers.
    :param layers: hidden layers per MLP.
    :param set_terms: ``"rule"`` (given the stability rule from the geometry), ``"learned"`` (a learned
        stability rule, fitted with the model) or ``"none"`` (pairwise only).
    :param epochs: passes over the pair samples (Adam, one-cycle learning-rate schedule).
    :param min_steps: at least this many optimiser steps.
    :param lr: peak learning rate.
    :param batch_size: pair samples per step.
    :param reach_unit_m: unit [m] of the grasp-pose lengths the reach MLP reads.
    :param pair_unit_m: unit [m] of the part-pair lengths the block and hold MLPs read (0.1: decimetres).
    """

    hidden: int = 128
    layers: int = 3
    set_terms: str = "rule"
    epochs: int = 10
    min_steps: int = 4000
    lr: float = 2e-3
    batch_size: int = 1024
    reach_unit_m: float = 1.0
    pair_unit_m: float = 0.1
    stability_hidden: int = 64
    stability_epochs: int = 10

    level = "frames3d"

    def __post_init__(self) -> None:
        where = "ValidityModel3DConfig"
        for name in ("hidden", "layers", "epochs", "batch_size", "stability_epochs"):
            check_int(f"{where}.{name}", getattr(self, name), lo=1)
        check_int(f"{where}.stability_hidden", self.stability_hidden, lo=1, hi=1024)
        check_int(f"{where}.min_steps", self.min_steps, lo=0)
        check_float(f"{where}.lr", self.lr, lo=0.0, lo_open=True)
        for name in ("reach_unit_m", "pair_unit_m"):
            check_float(f"{where}.{name}", getattr(self, name), lo=0.0, lo_open=True, hint="a length in metres")
        if self.set_terms not in SET_TERMS:
            raise ValueError(f"{where}.set_terms={self.set_terms!r} is not one of {SET_TERMS}")
        reach = mlp_size(REACH_DIM, self.hidden, self.layers)
        pair = mlp_size(PAIR_DIM, self.hidden, self.layers)
        check_model_size(f"{where}(hidden={self.hidden}, layers={self.layers})",
                         (reach[0] + 2 * pair[0], reach[1] + 2 * pair[1]), "hidden or layers")

    def to_dict(self) -> dict:
        return asdict(self)


def _mlp(cin: int, hidden: int, layers: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(cin if i == 0 else hidden, hidden), nn.SiLU()]
    mods.append(nn.Linear(hidden, 1))
    return nn.Sequential(*mods)


def _bits(states: np.ndarray, n: int) -> np.ndarray:
    return ((states[:, None] >> np.arange(n, dtype=np.int64)[None, :]) & 1).astype(np.float64)


class ValidityModel3D(nn.Module):
    """Learned reach, part-blocking and holder-blocking facts of the 3D level, composed with the set terms of
    :attr:`ValidityModel3DConfig.set_terms` (the module docstring).

    :param config: :class:`ValidityModel3DConfig`.
    :param robot: the robot whose facts the model learns (spec or name; None: the default robot).
    :param hold_budget: how many clusters may be held at a time (the level's constraint; the training tables').
    """

    level = "frames3d"
    assembly_type = Assembly3D

    def __init__(self, config: ValidityModel3DConfig | None = None, robot: RobotSpec | str | None = None,
                 hold_budget: int = 1) -> None:
        super().__init__()
        cfg = config or ValidityModel3DConfig()
        self.config = cfg
        self.robot = get_robot(robot)
        check_int("ValidityModel3D.hold_budget", hold_budget, lo=0)
        self.hold_budget = int(hold_budget)
        self.reach = _mlp(REACH_DIM, cfg.hidden, cfg.layers)
        self.block = _mlp(PAIR_DIM, cfg.hidden, cfg.layers)
        self.hold = _mlp(PAIR_DIM, cfg.hidden, cfg.layers)
        self.stability_net = StabilityNet(cfg.stability_hidden)
        self.stability_fitted = False
        self._cache: dict[Any, tuple] = {}
        self._learned: dict[Any, LearnedHoldState] = {}

    def train(self, mode: bool = True) -> ValidityModel3D:
        self._cache.clear()
        self._learned.clear()
        return super().train(mode)

    def with_set_terms(self, set_terms: str) -> ValidityModel3D:
        """The same learned facts (shared weights) composed with other set terms (:data:`SET_TERMS`).

        :raises ValueError: for ``"learned"`` when the model's stability network was not fitted.
        """
        if set_terms == "learned" and not self.stability_fitted:
            raise ValueError("ValidityModel3D.with_set_terms('learned'): this model's stability network was not "
                             "fitted; fit with ValidityModel3DConfig(set_terms='learned')")
        other = ValidityModel3D(dataclasses.replace(self.config, set_terms=set_terms), self.robot, self.hold_budget)
        other.load_state_dict(self.state_dict())
        other.stability_fitted = self.stability_fitted
        other.train_info = getattr(self, "train_info", {})
        return other.eval()

    def features(self, assembly: Assembly3D) -> GraspFeatures3D:
        """The inputs of ``assembly`` in this model's units."""
        cfg = self.config
        return grasp_features3d(assembly, float(self.robot.gripper_max_opening_mm), self.robot,
                                reach_unit_m=cfg.reach_unit_m, pair_unit_m=cfg.pair_unit_m)

    @torch.no_grad()
    def facts(self, assembly: Assembly3D) -> tuple:
        """``(p_reach (N, K), p_block (N, K, N), p_hold (N, K, N), neighbours (N,), grounded (N,), stability)``
        (padding slots have ``p_reach = 0``; ``[a, k, a]`` entries are 0; ``stability`` from the geometry)."""
        hit = self._cache.get(assembly)
        if hit is not None:
            return hit
        f = self.features(assembly)
        n = f.variant_mask.shape[0]
        off = (1.0 - torch.eye(n)).unsqueeze(1) * f.variant_mask.unsqueeze(-1)
        pr = torch.sigmoid(self.reach(f.reach).squeeze(-1)) * f.variant_mask
        pb = torch.sigmoid(self.block(f.pair).squeeze(-1)) * off
        ph = torch.sigmoid(self.hold(f.hold).squeeze(-1)) * off
        out = (pr.numpy().astype(np.float64), pb.numpy().astype(np.float64), ph.numpy().astype(np.float64),
               f.neighbours, f.grounded, stability_facts(assembly))
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[assembly] = out
        return out

    def valid_probabilities(self, assembly: Assembly3D, states: Sequence[int]) -> np.ndarray:
        """``p_valid`` (len(states), N) of every part in each state (0 for placed parts)."""
        pr, pb, ph, nb, grounded, stab = self.facts(assembly)
        n = pr.shape[0]
        s = np.asarray(list(states), dtype=np.int64)
        bits = _bits(s, n)
        log_free = np.einsum("bj,akj->bak", bits, np.log1p(-np.clip(pb, 0.0, 1.0 - 1e-12)))
        rule = self.config.set_terms != "none"
        if rule:
            stab = self._hold_source(assembly, stab, s)
            holders = np.array([stab.holder_parts(int(x)) if x else 0 for x in s.tolist()], dtype=np.int64)
            log_free = log_free + np.einsum("bj,akj->bak", _bits(holders, n), np.log1p(-np.clip(ph, 0.0, 1 - 1e-12)))
        p = 1.0 - np.prod(1.0 - pr[None] * np.exp(log_free), axis=2)
        supported = grounded[None, :] | ((s[:, None] & nb[None, :]) != 0)
        p = p * supported * (1.0 - bits)
        if rule:
            full = (1 << n) - 1
            for row, col in zip(*np.nonzero(p > 0), strict=True):
                after = int(s[row]) | (1 << int(col))
                held = stab.num_held(after)
                if held > self.hold_budget or (after == full and held):
                    p[row, col] = 0.0
        return p

    def _hold_source(self, assembly: Assembly3D, stab, states: np.ndarray):
        """What gives ``holder_parts`` / ``num_held``: the analytic rule's facts, or the learned rule (its
        network evaluated on the states and their successors in one batch)."""
        if self.config.set_terms != "learned":
            return stab
        learned = self._learned.get(assembly)
        if learned is None:
            if len(self._learned) > 256:
                self._learned.clear()
            learned = self._learned[assembly] = LearnedHoldState(self.stability_net, assembly)
        n = assembly.num_parts
        after = (states[:, None] | (np.int64(1) << np.arange(n, dtype=np.int64))[None, :]).reshape(-1)
        learned.prefetch(np.concatenate([states, after]).tolist())
        return learned

    def predict_table(self, assembly: Assembly3D, threshold: float = 0.5) -> FramesValidityTable:
        """The thresholded learned facts with the level's rule (stability from the geometry, this model's hold
        budget) as a :class:`~asp_gym.core3d.FramesValidityTable`."""
        pr, pb, ph, nb, grounded, stab = self.facts(assembly)
        w = 1 << np.arange(pr.shape[0], dtype=np.int64)
        blocked = ((pb >= threshold).astype(np.int64) * w[None, None, :]).sum(axis=2)
        held = ((ph >= threshold).astype(np.int64) * w[None, None, :]).sum(axis=2)
        return FramesValidityTable(reachable=pr >= threshold, blocked_by=blocked, holder_blocked=held,
                                   neighbours=np.array(nb), grounded=np.array(grounded), stability=stab,
                                   hold_budget=self.hold_budget)

    # ------------------------------------------------------------------ persistence (plain data)
    def to_plain(self) -> dict[str, Any]:
        return {"level": self.level, "config": self.config.to_dict(), "robot": robot_to_plain(self.robot),
                "hold_budget": self.hold_budget, "stability_fitted": self.stability_fitted,
                "state_dict": {k: v.detach().clone() for k, v in self.state_dict().items()}}

    @classmethod
    def from_plain(cls, d: dict[str, Any]) -> ValidityModel3D:
        """The model of :meth:`to_plain` data (as stored in checkpoints).

        :raises ValueError: when a config field is wrong or the weights do not fit it.
        """
        try:
            known = {k: v for k, v in d["config"].items() if k in ValidityModel3DConfig.__dataclass_fields__}
            m = cls(ValidityModel3DConfig(**known), robot=robot_from_plain(d.get("robot")),
                    hold_budget=int(d["hold_budget"]))
            m.load_state_dict(d["state_dict"], strict=True)
            m.stability_fitted = bool(d["stability_fitted"])
        except (KeyError, TypeError, AttributeError, RuntimeError) as exc:
            raise ValueError(f"ValidityModel3D.from_plain: not a stored 3D validity model ({type(exc).__name__}: "
                             f"{str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ''})") from None
        return m.eval()


def _targets(table: FramesValidityTable, f: GraspFeatures3D) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    n, kt = table.reachable.shape
    shift = np.arange(n, dtype=np.int64)[None, None, :]
    reach = torch.zeros(f.variant_mask.shape)
    reach[:, :kt] = torch.from_numpy(np.array(table.reachable, dtype=np.float32))
    block = torch.zeros(f.pair.shape[:3])
    block[:, :kt] = torch.from_numpy(((table.blocked_by[:, :, None] >> shift) & 1).astype(np.float32))
    hold = torch.zeros(f.hold.shape[:3])
    hold[:, :kt] = torch.from_numpy(((table.holder_blocked[:, :, None] >> shift) & 1).astype(np.float32))
    # the simulator computes the contact facts of reachable variants only
    pmask = (reach > 0.5).unsqueeze(-1) & ~torch.eye(n, dtype=torch.bool).unsqueeze(1)
    return reach, block, hold, pmask


def _hold_budget(records: Sequence) -> int:
    budgets = {int(_table(r).hold_budget) for r in records}
    if len(budgets) != 1:
        raise ValueError(f"fit_validity_model3d: the records mix hold budgets {sorted(budgets)}; fit one model per "
                         "budget")
    return budgets.pop()


def _table(rec) -> FramesValidityTable:
    return getattr(rec, "table", None) or rec.solution.table


def fit_validity_model3d(records: Iterable, config: ValidityModel3DConfig | None = None, *, seed: int = 0,
                         robot: RobotSpec | str | None = None, num_threads: int | None = None,
                         progress: bool = True) -> ValidityModel3D:
    """Fit a :class:`ValidityModel3D` to the validity tables of ``frames3d`` records (``.assembly``, ``.table``
    or ``.solution.table``); infeasible records count too (their tables are as exact).

    :param records: the labelled records.
    :param config: model size, set terms and training (:class:`ValidityModel3DConfig`).
    :param seed: seed of the initial weights and the sample order (the global torch RNG is left untouched).
    :param robot: the records' robot (default: ``records.robot`` when recorded, else the default robot).
    :param num_threads: torch intra-op threads while fitting (None: torch's setting).
    :param progress: progress bars on stderr.
    :return: the model in eval mode; ``model.train_info`` holds sample counts, losses and times. With
        ``config.set_terms == "learned"`` the stability network (:mod:`agents.stability_model3d`) is fitted too,
        to the held parts of every state of the tables.
    :raises ValueError: for no records, records of another level, or mixed hold budgets.
    """
    cfg = config or ValidityModel3DConfig()
    if robot is None:
        robot = getattr(records, "robot", None)
    recs = list(records)
    if not recs:
        raise ValueError("fit_validity_model3d: no records")
    bad = next((r for r in recs if getattr(r.assembly, "level", "flat") != "frames3d"), None)
    if bad is not None:
        raise ValueError("fit_validity_model3d: the records are not of the 'frames3d' level; use "
                         "agents.validity_model.fit_validity_model for flat records")
    with torch_threads(num_threads):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = ValidityModel3D(cfg, robot=robot, hold_budget=_hold_budget(recs))
        model = _fit(model, recs, cfg, seed, progress)
        if cfg.set_terms == "learned":
            t0 = time.perf_counter()
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                net, history = fit_stability_net(recs, cfg.stability_hidden, cfg.stability_epochs, seed=seed,
                                                 progress=progress)
            model.stability_net.load_state_dict(net.state_dict())
            model.stability_fitted = True
            model.train_info.update(stability_history=history, stability_seconds=time.perf_counter() - t0)
        return model.eval()


def _samples(model: ValidityModel3D, records: Sequence, progress: bool) -> list[Tensor]:
    from tqdm.auto import tqdm

    cols: list[list[Tensor]] = [[] for _ in range(6)]
    for rec in tqdm(records, desc="validity features 3d", unit="asm", leave=False, disable=not progress):
        f = model.features(rec.assembly)
        reach, block, hold, pmask = _targets(_table(rec), f)
        for col, value in zip(cols, (f.reach[f.variant_mask], reach[f.variant_mask], f.pair[pmask], block[pmask],
                                     f.hold[pmask], hold[pmask]), strict=True):
            col.append(value)
    return [torch.cat(c) for c in cols]


def _fit(model: ValidityModel3D, records: Sequence, cfg: ValidityModel3DConfig, seed: int,
         progress: bool) -> ValidityModel3D:
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    rx, ry, px, py, hx, hy = _samples(model, records, progress)
    prep = time.perf_counter() - t0
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(seed)
    lossf = nn.BCEWithLogitsLoss()
    steps = max(1, math.ceil(len(px) / cfg.batch_size))
    epochs = max(cfg.epochs, math.ceil(cfg.min_steps / steps))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=epochs * steps)
    bar = tqdm(total=epochs * steps, desc="fit_validity_model3d", unit="step", leave=False, disable=not progress)
    heads = ((model.reach, rx, ry), (model.block, px, py), (model.hold, hx, hy))
    history = []
    model.train()
    for epoch in range(epochs):
        perms = [torch.randperm(len(x), generator=gen) for _, x, _ in heads]
        sizes = [max(1, math.ceil(len(x) / steps)) for _, x, _ in heads]
        totals = [0.0, 0.0, 0.0]
        for i in range(steps):
            loss = torch.zeros(())
            for h, ((mlp, x, y), perm, size) in enumerate(zip(heads, perms, sizes, strict=True)):
                idx = perm[i * size:(i + 1) * size]
                if len(idx):
                    part = lossf(mlp(x[idx]).squeeze(-1), y[idx])
                    loss = loss + part
                    totals[h] += float(part.detach())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            bar.update(1)
        history.append({"epoch": epoch + 1, **{f"{name}_bce": t / steps
                                               for name, t in zip(("reach", "block", "hold"), totals, strict=True)}})
    bar.close()
    model.eval()
    model.train_info = {"history": history, "num_variant_samples": int(len(rx)), "num_pair_samples": int(len(px)),
                        "hold_budget": model.hold_budget, "prepare_seconds": prep,
                        "train_seconds": time.perf_counter() - t0 - prep}
    return model
