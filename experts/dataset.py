"""A loaded expert dataset: :func:`load_dataset` reads a directory (format: :mod:`experts.dataset_format`) into
a :class:`Dataset` of :class:`~experts.records.Record` s, with filters, seeded splits, k-fold and the
robot it was labelled with.

Writing a dataset is :mod:`experts.generate`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, overload

import numpy as np

from experts.dataset_format import MANIFEST
from experts.errors import DatasetError
from experts.manifest import read_manifest
from experts.records import Record
from experts.shard_reader import read_shard

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = ["Dataset", "load_dataset"]


class Dataset(Sequence[Record]):
    """A sequence of :class:`Record` s with filters and seeded splits.

    :ivar path: the dataset directory the records came from (subsets keep it; None if built in memory).
    :ivar manifest: the parsed ``manifest.json`` (subsets keep it; ``{}`` if built in memory).
    """

    def __init__(self, records: Iterable[Record], path: Path | None = None, manifest: dict | None = None) -> None:
        self.records: tuple[Record, ...] = tuple(records)
        self.path = path
        self.manifest = manifest or {}

    def _derive(self, records: Iterable[Record]) -> Dataset:
        return Dataset(records, self.path, self.manifest)

    def __len__(self) -> int:
        return len(self.records)

    @overload
    def __getitem__(self, i: int) -> Record: ...
    @overload
    def __getitem__(self, i: slice) -> Dataset: ...
    def __getitem__(self, i):
        if isinstance(i, slice):
            return self._derive(self.records[i])
        return self.records[i]

    def __iter__(self) -> Iterator[Record]:
        return iter(self.records)

    def __repr__(self) -> str:
        nf = sum(r.feasible for r in self.records)
        return f"Dataset({len(self)} records, {nf} feasible, path={str(self.path)!r})"

    @property
    def robot(self) -> RobotSpec | None:
        """The robot the records were labelled with: the registered robot of the manifest's
        ``params.robot``, moved to the recorded ``params.robot_spec`` base pose if that differs from the
        registered one. None for a dataset built in memory (no manifest). Loads MuJoCo.

        :raises DatasetError: when the manifest names a robot that is not registered.
        """
        params = self.manifest.get("params") if self.manifest else None
        if not isinstance(params, dict):
            return None
        from asp_gym.sim.robot import ROBOTS, get_robot

        where = MANIFEST if self.path is None else self.path / MANIFEST
        name = params.get("robot")
        if not isinstance(name, str) or name not in ROBOTS:
            raise DatasetError(f"{where}: field 'params.robot': unknown robot {name!r}; known robots: "
                               f"{', '.join(sorted(ROBOTS))} (the dataset needs the robot it was generated with)")
        spec = get_robot(name)
        recorded = params.get("robot_spec") or {}
        try:
            pos = tuple(float(v) for v in recorded.get("base_pos_m", spec.base_pos_m))
            yaw = float(recorded.get("base_yaw_deg", spec.base_yaw_deg))
        except (TypeError, ValueError, AttributeError):
            raise DatasetError(f"{where}: field 'params.robot_spec': expected base_pos_m (3 numbers) and "
                               f"base_yaw_deg, got {recorded!r}") from None
        if len(pos) != 3:
            raise DatasetError(f"{where}: field 'params.robot_spec.base_pos_m': needs 3 values, got {list(pos)}")
        if pos != tuple(spec.base_pos_m) or yaw != spec.base_yaw_deg:
            spec = dataclasses.replace(spec, base_pos_m=pos, base_yaw_deg=yaw)
        return spec

    @property
    def level(self) -> str:
        """The level of the records: the manifest's ``params.level`` (``"frames3d"``), else ``"flat"`` (a flat
        manifest has no level field; so has a dataset built in memory)."""
        params = self.manifest.get("params") if self.manifest else None
        return params.get("level", "flat") if isinstance(params, dict) else "flat"

    @property
    def hold_budget(self) -> int | None:
        """The hold budget the frames3d records were labelled with (``params.hold_budget``); None on the flat
        level."""
        params = self.manifest.get("params") if self.manifest else None
        return params.get("hold_budget") if isinstance(params, dict) else None

    # ------------------------------------------------------------------ subsets
    def filter(self, pred: Callable[[Record], bool]) -> Dataset:
        """The records for which ``pred(record)`` is true (order kept)."""
        return self._derive(r for r in self.records if pred(r))

    def feasible_only(self) -> Dataset:
        return self.filter(lambda r: r.feasible)

    def infeasible_only(self) -> Dataset:
        return self.filter(lambda r: not r.feasible)

    def by_size(self) -> dict[int, Dataset]:
        """``{num_parts: records of that size}``, sizes ascending."""
        groups: dict[int, list[Record]] = defaultdict(list)
        for r in self.records:
            groups[r.num_parts].append(r)
        return {n: self._derive(groups[n]) for n in sorted(groups)}

    def sizes(self) -> list[int]:
        return sorted({r.num_parts for r in self.records})

    # ------------------------------------------------------------------ splits
    def _strata(self) -> list[list[int]]:
        groups: dict[tuple[int, bool], list[int]] = defaultdict(list)
        for i, r in enumerate(self.records):
            groups[(r.num_parts, r.feasible)].append(i)
        return [groups[key] for key in sorted(groups)]

    def split(self, fractions: Sequence[float] = (0.8, 0.1, 0.1), seed: int = 0) -> tuple[Dataset, ...]:
        """A seeded random split by assembly, stratified by (size, feasibility).

        :param fractions: share of each part (>= 0, summing to 1); each stratum is cut at the rounded
            cumulative fractions, so every size/class keeps these proportions.
        :param seed: seed of the shuffle (same seed, same split).
        :returns: one Dataset per fraction, each in record order.
        """
        fr = np.asarray(fractions, dtype=float)
        if fr.ndim != 1 or fr.size < 1 or (fr < 0).any() or not math.isclose(fr.sum(), 1.0, abs_tol=1e-9):
            raise ValueError(f"fractions={tuple(fractions)} must be >= 0 and sum to 1")
        rng = np.random.default_rng(seed)
        parts: list[list[int]] = [[] for _ in fr]
        for idx in self._strata():
            perm = [idx[j] for j in rng.permutation(len(idx))]
            cuts = np.rint(np.cumsum(fr) * len(idx)).astype(int)
            cuts[-1] = len(idx)
            lo = 0
            for p, hi in enumerate(cuts):
                parts[p].extend(perm[lo:hi])
                lo = hi
        return tuple(self._derive(self.records[i] for i in sorted(p)) for p in parts)

    def split_by_size(
        self, test_sizes: Iterable[int], train_sizes: Iterable[int] | None = None
    ) -> tuple[Dataset, Dataset]:
        """Split for size transfer: ``(train, test)`` where test holds the assemblies whose number of parts
        is in ``test_sizes`` and train the others (or only those in ``train_sizes`` if given)."""
        test_set = {int(n) for n in test_sizes}
        train_set = None if train_sizes is None else {int(n) for n in train_sizes}
        if train_set is not None and train_set & test_set:
            raise ValueError(f"train_sizes and test_sizes overlap: {sorted(train_set & test_set)}")
        test = self.filter(lambda r: r.num_parts in test_set)
        train = self.filter(
            lambda r: r.num_parts not in test_set and (train_set is None or r.num_parts in train_set))
        return train, test

    def kfold(self, k: int, seed: int = 0) -> list[tuple[Dataset, Dataset]]:
        """``k`` seeded (train, test) folds by assembly, stratified by (size, feasibility): every record is
        in exactly one test fold; fold sizes differ by at most one per stratum."""
        if k < 2:
            raise ValueError(f"k={k} must be >= 2")
        if k > len(self):
            raise ValueError(f"k={k} folds for only {len(self)} records")
        rng = np.random.default_rng(seed)
        fold = np.empty(len(self), dtype=np.int64)
        offset = 0
        for idx in self._strata():
            perm = rng.permutation(len(idx))
            for pos, j in enumerate(perm):
                fold[idx[j]] = (pos + offset) % k
            offset += len(idx)  # rotate the start so small strata do not all fill fold 0 first
        return [
            (self._derive(r for r, f in zip(self.records, fold, strict=True) if f != i),
             self._derive(r for r, f in zip(self.records, fold, strict=True) if f == i))
            for i in range(k)
        ]


def load_dataset(path: str | os.PathLike, *, allow_incomplete: bool = False, verify: bool = True) -> Dataset:
    """Load a dataset directory written by :func:`experts.generate.generate_dataset`.

    :param path: the dataset directory.
    :param allow_incomplete: load the finished shards of an interrupted generation instead of raising.
    :param verify: check each shard's sha256 against the manifest.
    :raises DatasetError: for a missing or corrupt manifest or shard (naming the file and line), an
        unknown format version, or an incomplete dataset (unless ``allow_incomplete``).
    """
    path = Path(path)
    m = read_manifest(path)
    if not m["complete"] and not allow_incomplete:
        raise DatasetError(
            f"{path / MANIFEST}: incomplete dataset ({len(m['shards'])} of {m['num_shards']} shards); finish it "
            "with generate_dataset(..., resume=True) / `asp-gym generate --resume`, or pass allow_incomplete=True"
        )
    records: list[Record] = []
    for entry in sorted(m["shards"], key=lambda s: s["index"]):
        records.extend(read_shard(path, entry, verify))
    return Dataset(records, path, m)
