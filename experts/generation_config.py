"""What a generated dataset holds: :class:`GenerationConfig` (checked on construction) and the checks it
shares with :func:`experts.generate.generate_dataset`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from asp_gym.assembly import MAX_ASSEMBLY_PARTS
from asp_gym.checks import check_int
from experts.levels import LEVELS, generator_class

__all__ = ["GenerationConfig", "DEFAULT_SHARD_SIZE", "LEVELS"]

DEFAULT_SHARD_SIZE = 250
"""Records per shard file unless :attr:`GenerationConfig.shard_size` says otherwise."""

_GENERATOR_OWN = ("robot", "min_parts", "max_parts")  # AssemblyGenerator fields set from the config itself



@dataclass(frozen=True)
class GenerationConfig:
    """What a generated dataset holds (besides its number of assemblies) and how many processes make it.

    Every field is checked on construction (:class:`ValueError` naming the field; an unknown robot raises
    :class:`~asp_gym.errors.InvalidRobotError`, also a ValueError). ``workers`` does not change the data.

    :param infeasible_fraction: target share of infeasible assemblies in [0, 1]; the natural mix is
        rebalanced by drawing assemblies and keeping each while its class's quota is open. Default 0.1:
        the thesis's 18,000 feasible + 2,000 infeasible. None keeps the natural mix.
    :param min_parts: smallest assembly (parts, >= 1).
    :param max_parts: largest assembly (parts, at most asp_gym.MAX_ASSEMBLY_PARTS).
    :param size_weights: relative frequency of each size min_parts..max_parts among the draws, one
        non-negative weight per size (None: uniform). The kept mix differs where feasibility depends on size.
    :param robot: registered robot name (asp_gym.sim.robot.ROBOTS, e.g. iiwa7, iiwa7_offset, iiwa14).
    :param seed: dataset seed (>= 0); with the other fields it fixes every byte of every shard.
    :param workers: worker processes, or Ray tasks at a time (>= 1; None: all cores, or all the Ray
        cluster's CPUs); shards are the tasks.
    :param shard_size: records per shard file (>= 1).
    :param max_draws_per_record: give up (DatasetError) when a shard needs more than this many draws per
        record to fill its quotas (a class too rare in the natural mix); >= 1.
    :param generator_params: extra generator arguments (flat: AssemblyGenerator's, e.g. type_weights;
        frames3d: FrameGenerator's, e.g. kind_weights); min_parts, max_parts and robot come from the fields
        above. Not a command-line flag.
    :param backend: where the shards are computed: "processes" (this machine's worker processes) or
        "ray" (Ray tasks, pip install 'asp-gym[ray]'; see experts.ray_backend); does not change the data.
    :param address: Ray cluster address for backend "ray" (HOST:PORT as printed by `ray start --head`,
        ray://HOST:PORT or auto); None starts a local Ray cluster of `workers` CPUs for the run.
    :param level: "flat" (default: today's world, AssemblySeq-v0) or "frames3d" (3D frames under gravity,
        AssemblySeq3D-v0); recorded in the manifest for frames3d only, so flat manifests are unchanged.
    :param hold_budget: frames3d only: how many placed clusters may be held at a time (>= 0; default 1, a
        second gripper or a clamp); the flat level holds nothing and needs the default.
    """

    infeasible_fraction: float | None = 0.1
    min_parts: int = 3
    max_parts: int = 7
    size_weights: tuple[float, ...] | None = None
    robot: str = "iiwa7"
    seed: int = 0
    workers: int | None = None
    shard_size: int = DEFAULT_SHARD_SIZE
    max_draws_per_record: int = 100
    generator_params: Mapping[str, Any] | None = field(default=None, hash=False)
    backend: str = field(default="processes", metadata={"choices": ("processes", "ray")})
    address: str | None = None
    level: str = field(default="flat", metadata={"choices": LEVELS})
    hold_budget: int = 1

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise ValueError(f"level={self.level!r}: must be one of {', '.join(map(repr, LEVELS))}")
        _check_int("hold_budget", self.hold_budget, 0, "use hold_budget >= 0")
        if self.level == "frames3d" and isinstance(self.min_parts, int) and self.min_parts < 2:
            raise ValueError(f"min_parts={self.min_parts}: a frames3d assembly has at least 2 parts; use "
                             "min_parts >= 2")
        if self.level == "flat" and self.hold_budget != 1:
            raise ValueError(f"hold_budget={self.hold_budget}: the flat level holds nothing; set "
                             "level='frames3d' or leave hold_budget at 1")
        f = self.infeasible_fraction
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f <= 1.0):
            raise ValueError(f"infeasible_fraction={f!r}: must be a number in [0, 1], or None for the "
                             "natural mix")
        _check_int("min_parts", self.min_parts, 1, "use at least 1 part")
        _check_int("max_parts", self.max_parts, 1, "use at least 1 part")
        if self.max_parts > MAX_ASSEMBLY_PARTS:
            raise ValueError(f"max_parts={self.max_parts}: above asp_gym.MAX_ASSEMBLY_PARTS="
                             f"{MAX_ASSEMBLY_PARTS}; choose max_parts <= {MAX_ASSEMBLY_PARTS}")
        if self.min_parts > self.max_parts:
            raise ValueError(f"min_parts={self.min_parts} > max_parts={self.max_parts}: min_parts must be <= "
                             "max_parts (raise max_parts or lower min_parts)")
        if self.size_weights is not None:
            sizes = list(range(self.min_parts, self.max_parts + 1))
            try:
                w = tuple(float(x) for x in self.size_weights)
            except (TypeError, ValueError):
                w = ()
            if len(w) != len(sizes) or not all(math.isfinite(x) and x >= 0 for x in w) or sum(w) <= 0:
                raise ValueError(f"size_weights={_show(self.size_weights)}: needs {len(sizes)} non-negative "
                                 f"weights, one per size {sizes[0]}..{sizes[-1]}, not all zero (or None for "
                                 "uniform)")
            object.__setattr__(self, "size_weights", w)
        if not isinstance(self.robot, str):
            raise ValueError(f"robot={self.robot!r}: must be a registered robot name (a string)")
        from asp_gym.sim.robot import get_robot

        get_robot(self.robot)  # InvalidRobotError (a ValueError) listing the known robots
        _check_int("seed", self.seed, 0, "use a seed >= 0")
        if self.workers is not None:
            _check_int("workers", self.workers, 1, "use workers >= 1, or None for all cores")
        _check_int("shard_size", self.shard_size, 1, "use shard_size >= 1")
        _check_int("max_draws_per_record", self.max_draws_per_record, 1, "use max_draws_per_record >= 1")
        if self.generator_params is not None:
            gp = dict(self.generator_params)
            own = sorted(set(gp) & set(_GENERATOR_OWN))
            if own:
                raise ValueError(f"generator_params: {', '.join(own)} cannot be set here; set the "
                                 "GenerationConfig field(s) of the same name instead")
            _generator_params(gp, self.min_parts, self.max_parts, self.level)  # validate now, not in a worker
            object.__setattr__(self, "generator_params", gp)
        from experts.ray_backend import check_backend_args

        check_backend_args(self.backend, self.address)  # no connection yet: generate_dataset probes the address


def _show(v: Any) -> str:
    return repr(tuple(v)) if isinstance(v, (list, tuple)) else repr(v)


def _check_int(name: str, value: Any, lo: int, fix: str) -> None:
    check_int(f"GenerationConfig.{name}", value, lo=lo, hint=fix)


def _generator_params(extra: Mapping[str, Any] | None, min_parts: int, max_parts: int,
                      level: str = "flat") -> dict[str, Any]:
    """The full generator arguments of the level (without the robot), in manifest order; checked."""
    cls = generator_class(level)
    gparams = {f.name: getattr(cls(), f.name) for f in dataclasses.fields(cls) if f.name not in _GENERATOR_OWN}
    gparams.update(extra or {})
    gparams.update(min_parts=min_parts, max_parts=max_parts)
    try:
        cls(**gparams)
    except TypeError as exc:
        raise ValueError(f"generator_params: {exc}; see {cls.__module__}.{cls.__name__} for its "
                         "arguments") from None
    except ValueError as exc:
        raise ValueError(f"generator_params: {exc}") from None
    return gparams

