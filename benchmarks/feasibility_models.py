"""The models of one training set of :mod:`benchmarks.feasibility`: the networks, the learned validity
model and the fitted scorers, each trained once and cached on disk (:mod:`benchmarks.model_cache`:
``<out>/models/<tag>/<file>.pt`` with its key record), and shared by every scorer that needs them
(``agents.fit_feasibility(..., policy=...)`` reuses what it is given).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.model_cache import cached_file

__all__ = ["GivenModels", "TrainingSet", "parse_scorer"]


def parse_scorer(name: str) -> dict[str, Any]:
    """``"flow[latent, thesis]"`` -> the FeasibilityConfig changes (``method``, ``vectors``, ``network``, ...)."""
    name = name.strip()
    method, _, rest = name.partition("[")
    opts = [x.strip() for x in rest.rstrip("]").split(",") if x.strip()]
    ch: dict = {"method": method}
    if method in ("flow", "ocsvm"):
        ch["vectors"] = opts[0] if opts else "validity"
        if ch["vectors"] == "latent":
            ch["network"] = opts[1] if len(opts) > 1 else "relational"
    elif method == "set_size":
        ch["set_size"] = {"binary": bool(opts) and opts[0] == "binary"}
        ch["network"] = opts[1] if len(opts) > 1 else "thesis"
    elif method != "validity":
        raise SystemExit(f"--scorers: unknown scorer {name!r}")
    return ch


@dataclass(frozen=True)
class GivenModels:
    """The trained models a scorer reuses, as ``agents.fit_feasibility(..., policy=...)`` reads them:
    ``model`` (the network, or None when the scorer needs none), ``validity`` (the learned validity
    model, or None) and the ``robot`` they were trained for. A scorer of the validity model alone is
    given no network."""

    model: Any
    validity: Any
    robot: Any

    def __post_init__(self) -> None:
        for m in (self.model, self.validity):  # inference mode, as a BCPolicy puts the models it holds
            if m is not None:
                m.eval()

    def check_robot(self, robot, where: str = "records") -> None:
        """Raise ``RobotMismatchError`` unless ``robot`` is the robot the models were trained for."""
        from agents.bc_policy import RobotMismatchError
        from agents.checkpoint import same_robot
        from asp_gym.sim.robot import get_robot

        other = get_robot(robot)
        if not same_robot(other, self.robot):
            raise RobotMismatchError(f"the models were trained for robot {self.robot.name!r}, the {where} are of "
                                     f"{other.name!r}; fit them on the same dataset")


class TrainingSet:
    """The records of one training set and the models fitted on them, each trained at its first use and
    cached under ``<args.out>/models/<tag>/``.

    A seeded 20% of the feasible records (``held_out``, :func:`agents.feasibility.hold_out`) is kept from
    every model: the scorers' thresholds (and the flow's epoch) come from it; ``records`` are the rest.

    :param args: the benchmark's arguments (``out``, ``bc_epochs``, ``seed``, ``threads``, ``progress``,
        ``validity_min_steps``, ``flow_epochs``).
    :param records: the training records.
    :param tag: the training set's name (``train5``, ``train3-7``): the models' directory.
    :param data_key: what selects ``records`` (dataset, sizes, cap): part of every model's cache key.
    """

    def __init__(self, args, records, tag: str, data_key: dict) -> None:
        from agents.feasibility import hold_out

        self.records, self.held_out = hold_out(records, seed=args.seed)
        self.args, self.tag = args, tag
        self.data_key = {**data_key, "records": len(records), "seed": args.seed, "held_out": len(self.held_out)}
        self._cache: dict = {}

    def _cached(self, file: str, key: dict, make, load):
        if file not in self._cache:
            self._cache[file] = cached_file(self.args.out, f"{self.tag}/{file}", {**self.data_key, **key}, make, load)
        return self._cache[file]

    def network(self, variant: str, binary: bool):
        """The BCPolicy of the ``variant`` network behaviour-cloned on the records (``binary``: infeasible
        initial states too), without a validity model."""
        from agents import BCPolicy, TrainConfig, network_config, train_bc

        def make(path: Path):
            t0 = time.perf_counter()
            a = self.args
            tc = TrainConfig.thesis(epochs=a.bc_epochs, seed=a.seed, binary=binary, num_threads=a.threads, progress=a.progress)
            pol = train_bc(self.records, network=network_config(variant), train=tc, validity=False)
            pol.train_info["wall_seconds"] = time.perf_counter() - t0
            pol.save(path)
            print(f"{self.tag}: trained {variant}{' binary' if binary else ''} in "
                  f"{pol.train_info['wall_seconds']:.0f} s", flush=True)
            return pol

        key = {"network": variant, "binary": binary, "bc_epochs": self.args.bc_epochs}
        return self._cached(f"{variant}{'_binary' if binary else ''}", key, make, BCPolicy.load)

    def validity(self):
        """The learned validity model fitted on the feasible records."""
        from agents.validity_model import ValidityModel, ValidityModelConfig

        def make(path: Path):
            import torch

            from agents.validity_model import fit_validity_model
            from asp_gym.files import atomic_path

            a = self.args
            cfg = ValidityModelConfig.long_fit() if a.validity_min_steps is None else \
                ValidityModelConfig.long_fit(min_steps=a.validity_min_steps)
            t0 = time.perf_counter()
            vm = fit_validity_model([r for r in self.records if r.feasible], cfg, seed=a.seed, num_threads=a.threads)
            with atomic_path(path) as tmp:
                torch.save(vm.to_plain(), tmp)
            print(f"{self.tag}: fitted the validity model in {time.perf_counter() - t0:.0f} s", flush=True)
            return vm

        def load(path: Path):
            from agents.checkpoint import read_plain

            return ValidityModel.from_plain(read_plain(path, "cached validity model (delete it to refit)"))

        return self._cached("validity", {"validity_min_steps": self.args.validity_min_steps}, make, load)

    def models_for(self, changes: dict) -> GivenModels:
        """What the scorer of ``changes`` (:func:`parse_scorer`) needs: the network and/or the validity model."""
        from agents.feasibility import FeasibilityConfig
        from asp_gym.overrides import with_changes

        cfg = with_changes(FeasibilityConfig(), changes, where="--scorers")
        vm = self.validity() if cfg.uses_validity_model else None
        if cfg.uses_network:
            pol = self.network(cfg.network, cfg.set_size.binary)
            return GivenModels(pol.model, vm, pol.robot)
        return GivenModels(None, vm, vm.robot)

    def scorer(self, name: str):
        """The scorer ``name`` fitted on the records with the quantile rule (its models shared)."""
        from agents import FeasibilityScorer, fit_feasibility
        from agents.feasibility import FlowConfig

        changes = parse_scorer(name)
        if self.args.flow_epochs is not None:
            changes["flow"] = FlowConfig(epochs=self.args.flow_epochs)

        def make(path: Path):
            sc = fit_feasibility(self.records, policy=self.models_for(changes), val_records=self.held_out,
                                 seed=self.args.seed, num_threads=self.args.threads, **changes)
            sc.save(path)
            return sc

        file = "scorer_" + name.replace(" ", "").replace("[", "_").replace("]", "").replace(",", "_")
        key = {"scorer": name, "bc_epochs": self.args.bc_epochs, "validity_min_steps": self.args.validity_min_steps,
               "flow_epochs": self.args.flow_epochs}
        return self._cached(file, key, make, FeasibilityScorer.load)
