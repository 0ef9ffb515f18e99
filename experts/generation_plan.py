"""Planning a dataset generation: every argument of :func:`experts.generate.generate_dataset` checked,
and what the run derives from them (the manifest's ``params``, the shard quotas), before anything is
written."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from asp_gym.overrides import with_changes
from experts.generation_config import GenerationConfig, _check_int, _generator_params

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = ["Plan", "plan_generation"]


@dataclass(frozen=True)
class Plan:
    """Everything a run derives from its checked arguments, before it writes anything.

    :param path: the dataset directory.
    :param num: the number of assemblies (records).
    :param config: the config with the keyword overrides applied.
    :param spec: the robot to label with.
    :param gparams: the full generator arguments of the level (without the robot).
    :param params: the manifest's ``params``.
    :param quotas: (start, num_records, num_infeasible) per shard.
    :param n_inf: the infeasible records in all (None: the natural mix).
    :param n_workers: worker processes asked for.
    """

    path: Path
    num: int
    config: GenerationConfig
    spec: RobotSpec
    gparams: dict[str, Any]
    params: dict[str, Any]
    quotas: list[tuple[int, int, int | None]]
    n_inf: int | None
    n_workers: int


def _checked_config(config: GenerationConfig | None, overrides: dict[str, Any],
                    robot: str | RobotSpec | None) -> tuple[GenerationConfig, RobotSpec]:
    """``config`` with the keyword ``overrides`` (changes of its fields) and ``robot`` applied, re-checked;
    and the RobotSpec to label with."""
    spec = _resolve_robot(robot, config.robot)
    overrides = dict(overrides)
    if spec.name != config.robot:
        overrides["robot"] = spec.name
    if overrides:
        if "min_parts" in overrides or "max_parts" in overrides:
            n_old = config.max_parts - config.min_parts + 1
            lo, hi = overrides.get("min_parts", config.min_parts), overrides.get("max_parts", config.max_parts)
            n_new = hi - lo + 1 if isinstance(lo, int) and isinstance(hi, int) else n_old  # else: the field check
            if config.size_weights is not None and "size_weights" not in overrides and n_new != n_old:
                raise ValueError(f"min_parts/max_parts override the config's size range, but its size_weights "
                                 f"has {n_old} weights; pass size_weights for the new range too")
        config = with_changes(config, overrides, where="generate_dataset")  # re-checks every field
    return config, spec


def plan_generation(path: Any, num_assemblies: Any, config: GenerationConfig | None, max_new_shards: Any,
          robot: str | RobotSpec | None, overrides: dict[str, Any]) -> Plan:
    """Check every argument (nothing is written) and derive the run's plan."""
    if config is None:
        config = GenerationConfig()
    elif not isinstance(config, GenerationConfig):
        raise ValueError(f"config={config!r}: must be an experts.GenerationConfig (or None for the defaults)")
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path={path!r}: must be a directory path (str or os.PathLike)")
    _check_int("num_assemblies", num_assemblies, 1, "generate at least 1 assembly")
    if max_new_shards is not None:
        _check_int("max_new_shards", max_new_shards, 0, "use max_new_shards >= 0, or None for all shards")
    config, spec = _checked_config(config, overrides, robot)
    path = Path(path)
    _check_path(path)
    num = int(num_assemblies)
    gparams = _generator_params(config.generator_params, config.min_parts, config.max_parts, config.level)
    params = _manifest_params(num, config, spec, gparams)
    frac = None if config.infeasible_fraction is None else Fraction(str(config.infeasible_fraction))
    quotas = _quotas(num, config.shard_size, frac)
    n_inf = None if frac is None else sum(q[2] for q in quotas)
    n_workers = (os.cpu_count() or 1) if config.workers is None else int(config.workers)
    return Plan(path, num, config, spec, gparams, params, quotas, n_inf, n_workers)


def _resolve_robot(robot: str | RobotSpec | None, default: str) -> RobotSpec:
    """The RobotSpec to label with: ``robot`` (a registered name, or a RobotSpec of a registered robot,
    e.g. moved with :meth:`~asp_gym.sim.robot.RobotSpec.with_base`), else the config's ``default``."""
    from asp_gym.sim.robot import ROBOTS, RobotSpec, get_robot

    if robot is None:
        return get_robot(default)
    if isinstance(robot, str):
        return get_robot(robot)  # InvalidRobotError (a ValueError) listing the known robots
    if not isinstance(robot, RobotSpec):
        raise ValueError(f"robot={robot!r}: must be a registered robot name or an asp_gym RobotSpec")
    reg = ROBOTS.get(robot.name)
    if reg is None or dataclasses.replace(robot, base_pos_m=reg.base_pos_m, base_yaw_deg=reg.base_yaw_deg) != reg:
        raise ValueError(f"robot={robot.name!r}: a RobotSpec must be a registered robot "
                         f"({', '.join(sorted(ROBOTS))}) with at most its base pose changed, so the dataset "
                         "can name it; register it first")
    return robot


def _check_path(path: Path) -> None:
    """The dataset directory must be, or be creatable as, a writable directory (OutputPathError, exit 6)."""
    from asp_gym.files import check_output_dir

    check_output_dir(path, "dataset directory")


def _manifest_params(num: int, cfg: GenerationConfig, spec: RobotSpec, gparams: dict[str, Any]) -> dict[str, Any]:
    """The manifest's ``params``: everything a shard's content depends on (in the on-disk key order). A
    frames3d dataset adds ``level`` and ``hold_budget``; a flat one has neither (its manifest, and so the
    committed suite hashes, stay as they were)."""
    n_sizes = cfg.max_parts - cfg.min_parts + 1
    w = np.ones(n_sizes) if cfg.size_weights is None else np.asarray(cfg.size_weights, dtype=float)
    level = {} if cfg.level == "flat" else {"level": cfg.level, "hold_budget": int(cfg.hold_budget)}
    return {
        "num_assemblies": int(num),
        "infeasible_fraction": cfg.infeasible_fraction,
        "min_parts": cfg.min_parts,
        "max_parts": cfg.max_parts,
        "size_weights": [float(x) for x in w / w.sum()],
        "robot": spec.name,
        "robot_spec": {"base_pos_m": list(spec.base_pos_m), "base_yaw_deg": spec.base_yaw_deg, "mjcf": spec.mjcf},
        "seed": int(cfg.seed),
        "shard_size": int(cfg.shard_size),
        "generator": json.loads(json.dumps(gparams, default=list)),
        "max_draws_per_record": int(cfg.max_draws_per_record),
        **level,
    }


def _quotas(num: int, shard_size: int, frac: Fraction | None) -> list[tuple[int, int, int | None]]:
    """(start, num_records, num_infeasible) per shard; the infeasible total is round(num * frac)."""
    out = []
    for start in range(0, num, shard_size):
        stop = min(num, start + shard_size)
        if frac is None:
            out.append((start, stop - start, None))
        else:
            inf = math.floor(stop * frac + Fraction(1, 2)) - math.floor(start * frac + Fraction(1, 2))
            out.append((start, stop - start, inf))
    return out
