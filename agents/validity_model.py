"""A learned validity model: the robot's reachability and collision facts predicted from geometry.

Not in the thesis. The thesis's network predicts the expert's action sets directly, so whether a whole
sequence is executable rests on every step's prediction, including in states off the expert tree that
it never saw in training. The simulator's validity, however, has a fixed structure
(:class:`~asp_gym.core.ValidityTable`): placing part ``a`` in state ``s`` is valid when ``a`` touches a
placed part (or is a profile placed first) and some grasp variant ``k`` of ``a`` is reachable and
collides with none of the placed parts along its descent. Those facts are per part, per variant and per
part *pair*, and they do not depend on the state. This model learns them from the validity tables of a
dataset:

* ``p_reach[a, k]``: variant ``k`` of part ``a`` is reachable (inverse kinematics), from the grasp pose in
  the robot's workspace;
* ``p_block[a, k, j]``: placed part ``j`` collides with that descent, from part ``j``'s pose in the tool
  frame of the grasp;

and composes them exactly for any state::

    p_valid(a | s) = supported(a, s) * (1 - prod_k (1 - p_reach[a, k] * prod_{j in s} (1 - p_block[a, k, j])))

Contact (``supported``) and the profiles-first rule are geometry, computed exactly from the assembly as
the simulator does. Everything here is a function of the part poses: no simulator runs at planning time.
Thresholded at 0.5 the probabilities give a :class:`~asp_gym.core.ValidityTable` (:meth:`predict_table`).

A fitted model is specific to the robot and gripper of the dataset it was fitted on: the grasp poses
enter in that robot's base frame, and the model keeps the robot (:attr:`ValidityModel.robot`, saved with
it). ``asp-gym generate --robot`` chooses the robot of a dataset.

Units: the geometry comes in metres (:mod:`asp_gym.geometry`, including the one base-frame transform);
the MLPs read lengths in the units of the config, :attr:`ValidityModelConfig.reach_unit_m` (metres) for
the grasp pose and :attr:`ValidityModelConfig.pair_unit_m` (decimetres) for the part-pair geometry, the
scales every stored model was trained with.
"""

from __future__ import annotations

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
from asp_gym.assembly import Assembly
from asp_gym.checks import check_float, check_int
from asp_gym.core import ValidityTable, support_facts
from asp_gym.geometry import base_pose, part_centres_m
from asp_gym.parts import FLAT_PART_TYPES
from asp_gym.sim.grasps import MAX_VARIANTS, grasp_point, grasp_variants
from asp_gym.sim.robot import RobotSpec, get_robot

__all__ = ["ValidityModelConfig", "ValidityModel", "GraspFeatures", "grasp_features", "fit_validity_model",
           "validity_model_size"]

_NUM_TYPES = len(FLAT_PART_TYPES)
REACH_DIM = 2 + 3 + 2 + _NUM_TYPES + MAX_VARIANTS
"""Per-variant inputs: tcp x, y in the robot base frame and its distance from the base (lengths in
``reach_unit_m``), azimuth (sin, cos) from the base; tool yaw relative to the base (sin, cos); part type
one-hot; variant slot one-hot."""
PAIR_DIM = 3 + 4 + 2 + 2 * _NUM_TYPES + MAX_VARIANTS + 3
"""Per (variant, other part) inputs: other part's centre in the tool frame (x, y, distance; lengths in
``pair_unit_m``); its yaw relative to the tool (sin, cos of 1x and 2x); its centre in the placed part's
frame (x, y in ``pair_unit_m``); both part types one-hot; variant slot one-hot; tcp distance from the base
(in ``reach_unit_m``) and azimuth (sin, cos)."""


def validity_model_size(config: Any) -> tuple[int, int]:
    """``(parameters, linear layers)`` of a :class:`~agents.validity_model.ValidityModel` of ``config``
    (its reach and block MLPs)."""
    reach = mlp_size(REACH_DIM, config.hidden, config.layers)
    block = mlp_size(PAIR_DIM, config.hidden, config.layers)
    return reach[0] + block[0], reach[1] + block[1]


@dataclass(frozen=True)
class ValidityModelConfig:
    """The two MLPs (reach and block), the gripper stroke that defines the grasp variants, and training.

    Training defaults (issue 23): 6 epochs, at least 700 optimiser steps, peak rate 0.02 (until session 12: 10
    epochs, at least 4,000 steps, peak 0.002). On the first 1,200 feasible ``flat-v0`` train assemblies (137
    steps an epoch) that is 822 steps instead of 4,110, a 7 s fit instead of 33 s (load 3.3-4.0), and the model
    is as good on the 900 feasible ``flat-v0`` val assemblies (``benchmarks/results/bc_defaults_speed.md``): its table
    disagrees with the simulator's on 0.044% of the (state, unplaced part) pairs (0.062% before) and the default
    planner's top-1 plan replays on 900 of 900 (899 before). Screened on val: at the old rate fewer steps were
    worse; at 0.01-0.02, 700-1,000 steps were as good (two seeds).

    :param hidden: width of the hidden layers.
    :param layers: hidden layers per MLP.
    :param max_opening_mm: gripper stroke [mm] (the variants of :func:`asp_gym.sim.grasps.grasp_variants`).
    :param epochs: passes over the pair samples (Adam, one-cycle learning-rate schedule).
    :param min_steps: at least this many optimiser steps (more epochs for small datasets).
    :param lr: peak learning rate.
    :param batch_size: pair samples per step.
    :param reach_unit_m: the unit [m] of the grasp-pose lengths the reach MLP reads (input = length [m] /
        unit; 1.0: metres, as every model stored without this field was trained).
    :param pair_unit_m: the unit [m] of the part-pair lengths the block MLP reads (0.1: decimetres, as
        every model stored without this field was trained).
    """

    hidden: int = 128
    layers: int = 3
    max_opening_mm: float = 85.0
    epochs: int = 6
    min_steps: int = 700
    lr: float = 2e-2
    batch_size: int = 1024
    reach_unit_m: float = 1.0
    pair_unit_m: float = 0.1

    def __post_init__(self) -> None:
        where = "ValidityModelConfig"
        for name in ("hidden", "layers", "epochs", "batch_size"):
            check_int(f"{where}.{name}", getattr(self, name), lo=1)
        check_int(f"{where}.min_steps", self.min_steps, lo=0)
        check_float(f"{where}.lr", self.lr, lo=0.0, lo_open=True)
        check_float(f"{where}.max_opening_mm", self.max_opening_mm, lo=0.0, lo_open=True)
        for name in ("reach_unit_m", "pair_unit_m"):
            check_float(f"{where}.{name}", getattr(self, name), lo=0.0, lo_open=True,
                        hint="a length in metres (0.1: decimetres)")
        check_model_size(f"{where}(hidden={self.hidden}, layers={self.layers})", validity_model_size(self),
                         "hidden or layers")  # before anything is built

    @classmethod
    def long_fit(cls, **changes) -> ValidityModelConfig:
        """The fit of the defaults until session 12: 10 epochs, at least 4,000 steps, peak rate 0.002 (every
        committed benchmark figure of a learned validity model measured before then used it); ``changes``
        replace fields."""
        return cls(**{"epochs": 10, "min_steps": 4000, "lr": 2e-3, **changes})

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class GraspFeatures:
    """Inputs of one assembly: ``reach`` (N, K, REACH_DIM), ``pair`` (N, K, N, PAIR_DIM), ``variant_mask``
    (N, K) real variant slots, plus the exact geometric facts ``neighbours`` (N,) and ``first_allowed`` (N,)."""

    reach: Tensor
    pair: Tensor
    variant_mask: Tensor
    neighbours: np.ndarray
    first_allowed: np.ndarray


def grasp_features(assembly: Assembly, max_opening_mm: float = 85.0, robot=None, *, reach_unit_m: float = 1.0,
                   pair_unit_m: float = 1.0) -> GraspFeatures:
    """The model's inputs for ``assembly``: grasp poses in ``robot``'s base frame (None: the default robot),
    the other parts relative to each grasp (:data:`REACH_DIM`, :data:`PAIR_DIM`).

    :param reach_unit_m: unit [m] of the grasp-pose lengths (default: metres).
    :param pair_unit_m: unit [m] of the part-pair lengths (default: metres; a :class:`ValidityModel`
        passes its config's units).
    """
    pose = base_pose(robot)
    parts = assembly.parts
    n, k = len(parts), MAX_VARIANTS
    reach = np.zeros((n, k, REACH_DIM), np.float32)
    pair = np.zeros((n, k, n, PAIR_DIM), np.float32)
    vmask = np.zeros((n, k), bool)
    cx_m, cy_m = part_centres_m(assembly)
    cx, cy = cx_m / pair_unit_m, cy_m / pair_unit_m
    pyaw = np.radians([p.yaw_deg for p in parts])
    types = np.eye(_NUM_TYPES)[[int(p.type) for p in parts]]  # (N, T)
    eye_v = np.eye(k)
    t0 = 2 * _NUM_TYPES
    for a, part in enumerate(parts):
        ca, sa = math.cos(pyaw[a]), math.sin(pyaw[a])
        ex, ey = cx - cx[a], cy - cy[a]
        px, py = ca * ex + sa * ey, -sa * ex + ca * ey
        for v_i, v in enumerate(grasp_variants(part.type, max_opening_mm)):
            (gx, gy, _), yaw = grasp_point(part, v)  # world frame [m], [rad]
            lx, ly = (float(t) for t in pose.to_base(gx, gy))
            r, az = math.hypot(lx, ly), math.atan2(ly, lx)
            rel_yaw = yaw - pose.yaw_rad
            reach[a, v_i, :7] = (lx / reach_unit_m, ly / reach_unit_m, r / reach_unit_m, math.sin(az), math.cos(az),
                                 math.sin(rel_yaw), math.cos(rel_yaw))
            reach[a, v_i, 7:7 + _NUM_TYPES] = types[a]
            reach[a, v_i, 7 + _NUM_TYPES:] = eye_v[v_i]
            vmask[a, v_i] = True
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = cx - gx / pair_unit_m, cy - gy / pair_unit_m
            tx, ty = c * dx + s * dy, -s * dx + c * dy
            rel = pyaw - yaw
            row = pair[a, v_i]
            row[:, 0], row[:, 1], row[:, 2] = tx, ty, np.hypot(tx, ty)
            row[:, 3], row[:, 4], row[:, 5], row[:, 6] = np.sin(rel), np.cos(rel), np.sin(2 * rel), np.cos(2 * rel)
            row[:, 7], row[:, 8] = px, py
            row[:, 9:9 + _NUM_TYPES] = types[a]
            row[:, 9 + _NUM_TYPES:9 + t0] = types
            row[:, 9 + t0:9 + t0 + k] = eye_v[v_i]
            row[:, 9 + t0 + k:] = (r / reach_unit_m, math.sin(az), math.cos(az))
            row[a] = 0.0
    nb, first = support_facts(assembly)
    return GraspFeatures(torch.from_numpy(reach), torch.from_numpy(pair), torch.from_numpy(vmask), nb, first)


def _mlp(cin: int, hidden: int, layers: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(cin if i == 0 else hidden, hidden), nn.SiLU()]
    mods.append(nn.Linear(hidden, 1))
    return nn.Sequential(*mods)


class ValidityModel(nn.Module):
    """Learned reachability and pairwise collision facts; validity probabilities for any state.

    :param config: :class:`ValidityModelConfig`.
    :param robot: the robot whose facts the model learns (a :class:`~asp_gym.sim.RobotSpec` or name;
        None: the default robot). Its base pose defines the frame of the grasp inputs.
    """

    def __init__(self, config: ValidityModelConfig | None = None, robot: RobotSpec | str | None = None) -> None:
        super().__init__()
        cfg = config or ValidityModelConfig()
        self.config = cfg
        self.robot = get_robot(robot)
        self.reach = _mlp(REACH_DIM, cfg.hidden, cfg.layers)
        self.block = _mlp(PAIR_DIM, cfg.hidden, cfg.layers)
        self._cache: dict[Any, tuple] = {}

    def train(self, mode: bool = True) -> ValidityModel:
        self._cache.clear()  # the cached facts belong to the current weights
        return super().train(mode)

    def features(self, assembly: Assembly) -> GraspFeatures:
        """The inputs of ``assembly`` in this model's units (:attr:`ValidityModelConfig.pair_unit_m` and
        ``reach_unit_m``)."""
        cfg = self.config
        return grasp_features(assembly, cfg.max_opening_mm, self.robot, reach_unit_m=cfg.reach_unit_m,
                              pair_unit_m=cfg.pair_unit_m)

    @torch.no_grad()
    def facts(self, assembly: Assembly) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(p_reach (N, K), p_block (N, K, N), neighbours (N,), first_allowed (N,))`` of ``assembly``
        (padding variant slots have ``p_reach = 0``; ``p_block[a, k, a] = 0``)."""
        key = assembly
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        f = self.features(assembly)  # (plain MLPs: no train/eval difference)
        pr = torch.sigmoid(self.reach(f.reach).squeeze(-1)) * f.variant_mask
        pb = torch.sigmoid(self.block(f.pair).squeeze(-1))
        n = pb.shape[0]
        pb = pb * (1.0 - torch.eye(n)).unsqueeze(1) * f.variant_mask.unsqueeze(-1)
        out = (pr.numpy().astype(np.float64), pb.numpy().astype(np.float64), f.neighbours, f.first_allowed)
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = out
        return out

    def valid_probabilities(self, assembly: Assembly, states: Sequence[int]) -> np.ndarray:
        """``p_valid`` (len(states), N) of every part in each state (0 for placed parts)."""
        pr, pb, nb, first = self.facts(assembly)
        n = pr.shape[0]
        s = np.asarray(list(states), dtype=np.int64)[:, None]
        bits = ((s >> np.arange(n, dtype=np.int64)[None, :]) & 1).astype(np.float64)  # (B, N)
        log_free = np.log1p(-np.clip(pb, 0.0, 1.0 - 1e-12))  # (N, K, N)
        free = pr[None] * np.exp(np.einsum("bj,akj->bak", bits, log_free))  # (B, N, K)
        p = 1.0 - np.prod(1.0 - free, axis=2)
        supported = np.where(s == 0, first[None, :], (s & nb[None, :]) != 0)
        return p * supported * (1.0 - bits)

    def predict_table(self, assembly: Assembly, threshold: float = 0.5) -> ValidityTable:
        """The thresholded facts as a :class:`~asp_gym.core.ValidityTable` (planner ``validate=``)."""
        pr, pb, nb, first = self.facts(assembly)
        n = pr.shape[0]
        w = (1 << np.arange(n, dtype=np.int64))
        blocked = ((pb >= threshold).astype(np.int64) * w[None, None, :]).sum(axis=2)
        return ValidityTable(reachable=pr >= threshold, blocked_by=blocked, neighbours=nb.copy(),
                             first_allowed=first.copy())

    # ------------------------------------------------------------------ persistence (plain data)
    def to_plain(self) -> dict[str, Any]:
        return {"config": self.config.to_dict(), "robot": robot_to_plain(self.robot),
                "state_dict": {k: v.detach().clone() for k, v in self.state_dict().items()}}

    @classmethod
    def from_plain(cls, d: dict[str, Any]) -> ValidityModel:
        """The model of :meth:`to_plain` data (as stored in checkpoints).

        :raises ValueError: when a config field is wrong, the config asks for a model above the size guard
            (:mod:`agents.size_guard`; checked before anything is built), or the weights do not fit it.
        """
        try:
            known = {k: v for k, v in d["config"].items() if k in ValidityModelConfig.__dataclass_fields__}
            config = ValidityModelConfig(**known)  # its checks bound the model's size before it is built
            m = cls(config, robot=robot_from_plain(d.get("robot")))
            m.load_state_dict(d["state_dict"], strict=True)
        except (KeyError, TypeError, AttributeError, RuntimeError) as exc:
            raise ValueError(f"ValidityModel.from_plain: not a stored validity model ({type(exc).__name__}: "
                             f"{str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ''})") from None
        return m.eval()


def _targets(table: ValidityTable, f: GraspFeatures) -> tuple[Tensor, Tensor, Tensor]:
    n = table.num_parts
    kt = table.reachable.shape[1]
    reach = torch.zeros(f.variant_mask.shape)
    reach[:, :kt] = torch.from_numpy(np.array(table.reachable, dtype=np.float32))
    bits = (table.blocked_by[:, :, None] >> np.arange(n, dtype=np.int64)[None, None, :]) & 1
    block = torch.zeros(f.pair.shape[:3])
    block[:, :kt] = torch.from_numpy(np.array(bits, dtype=np.float32))
    # blocking facts matter (and are computed by the simulator) only for reachable variants
    pmask = (reach > 0.5).unsqueeze(-1) & ~torch.eye(n, dtype=torch.bool).unsqueeze(1)
    return reach, block, pmask


def fit_validity_model(records: Iterable, config: ValidityModelConfig | None = None, *, seed: int = 0,
                       robot: RobotSpec | str | None = None, num_threads: int | None = None,
                       progress: bool = True) -> ValidityModel:
    """Fit a :class:`ValidityModel` to the validity tables of dataset records (``.assembly``, ``.table``
    or ``.solution.table``); infeasible records count too (their tables are as exact).

    Adam with a one-cycle schedule over ``config.epochs`` passes of the pair samples, extended to at least
    ``config.min_steps`` optimiser steps for small datasets. The global torch RNG is left untouched.

    :param records: the labelled records (an :func:`experts.load_dataset` dataset or a list of records).
    :param config: model size and training (:class:`ValidityModelConfig`).
    :param seed: seed of the initial weights and the sample order.
    :param robot: the robot of the records (default: ``records.robot`` when the dataset records one, else
        the default robot).
    :param num_threads: torch intra-op threads while fitting (None: torch's setting).
    :param progress: show progress bars on stderr (of the records' features, then of the optimiser steps);
        False keeps the fit silent.
    :return: the model in eval mode; ``model.train_info`` holds the sample counts, the final training
        losses and the time.
    """
    cfg = config or ValidityModelConfig()
    if robot is None:
        robot = getattr(records, "robot", None)
    with torch_threads(num_threads):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = ValidityModel(cfg, robot=robot)
        return _fit(model, records, cfg, seed, progress)


def _fit(model: ValidityModel, records: Iterable, cfg: ValidityModelConfig, seed: int, progress: bool) -> ValidityModel:
    lr, batch_size, epochs, min_steps = cfg.lr, cfg.batch_size, cfg.epochs, cfg.min_steps
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    rx, ry, px, py = [], [], [], []
    for rec in tqdm(records, desc="validity features", unit="asm", leave=False, disable=not progress,
                    dynamic_ncols=True):
        table = getattr(rec, "table", None) or rec.solution.table
        f = model.features(rec.assembly)
        reach, block, pmask = _targets(table, f)
        rx.append(f.reach[f.variant_mask])
        ry.append(reach[f.variant_mask])
        px.append(f.pair[pmask])
        py.append(block[pmask])
    if not rx:
        raise ValueError("fit_validity_model: no records")
    rx_t, ry_t, px_t, py_t = torch.cat(rx), torch.cat(ry), torch.cat(px), torch.cat(py)
    prep = time.perf_counter() - t0
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    lossf = nn.BCEWithLogitsLoss()
    history = []
    steps = max(1, math.ceil(len(px_t) / batch_size))
    epochs = max(int(epochs), math.ceil(min_steps / steps))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=epochs * steps)
    bar = tqdm(total=epochs * steps, desc="fit_validity_model", unit="step", leave=False, disable=not progress,
               dynamic_ncols=True)
    model.train()
    for epoch in range(epochs):
        perm_p = torch.randperm(len(px_t), generator=gen)
        perm_r = torch.randperm(len(rx_t), generator=gen)
        rb = max(1, math.ceil(len(rx_t) / steps))
        tot_b = tot_r = 0.0
        for i in range(steps):
            ip = perm_p[i * batch_size:(i + 1) * batch_size]
            ir = perm_r[i * rb:(i + 1) * rb]
            lb = lossf(model.block(px_t[ip]).squeeze(-1), py_t[ip])
            lr_ = lossf(model.reach(rx_t[ir]).squeeze(-1), ry_t[ir]) if len(ir) else torch.zeros(())
            loss = lb + lr_
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            tot_b += float(lb.detach())
            tot_r += float(lr_.detach())
            bar.update(1)
        history.append({"epoch": epoch + 1, "block_bce": tot_b / steps, "reach_bce": tot_r / steps})
        bar.set_postfix(epoch=f"{epoch + 1}/{epochs}", block=f"{tot_b / steps:.4f}", reach=f"{tot_r / steps:.4f}")
    bar.close()
    model.eval()
    model.train_info = {"history": history, "num_pair_samples": int(len(px_t)),
                        "num_variant_samples": int(len(rx_t)), "prepare_seconds": prep,
                        "train_seconds": time.perf_counter() - t0 - prep}
    return model
