"""Expert-labelled assembly datasets: the on-disk format, its record/table codec, loading, splits.

Writing a dataset (shard tasks, workers, atomic writes, resume) is :mod:`experts.generate`; this module
reads and verifies what it wrote.

On-disk format ``asp_gym.expert_dataset``, version 1
====================================================

A dataset is a directory::

    manifest.json
    shard-00000.jsonl.gz
    shard-00001.jsonl.gz
    ...

``manifest.json`` (UTF-8 JSON object):

=====================  =================================================================================
key                    content
=====================  =================================================================================
``format``             ``"asp_gym.expert_dataset"``
``format_version``     ``1``
``package_version``    version of ``asp_gym`` that generated the data (generator + simulator)
``params``             everything a shard's content depends on: ``num_assemblies``, ``infeasible_fraction``
                       (``null``: the generator's natural mix, no rebalancing), ``min_parts``,
                       ``max_parts``, ``size_weights`` (normalised, one per size), ``robot`` (name),
                       ``robot_spec`` (``base_pos_m``, ``base_yaw_deg``, ``mjcf``; with ``robot`` it gives
                       :attr:`Dataset.robot`), ``seed``, ``shard_size``, ``generator`` (the
                       :class:`~asp_gym.generator.AssemblyGenerator` parameters), ``max_draws_per_record``
``requested``          ``num_assemblies``, ``num_feasible``, ``num_infeasible`` (null without rebalancing)
``num_shards``         number of shards when complete
``shards``             completed shards, sorted by index: ``index``, ``file``, ``num_records``,
                       ``num_feasible``, ``num_infeasible``, ``draws`` (assemblies drawn from the natural
                       mix to fill the quotas), ``drawn_by_size`` (``{size: [feasible, infeasible]}``
                       of all draws, i.e. the natural mix), ``sha256`` of the shard file
``complete``           whether every shard is done
=====================  =================================================================================

Each shard is gzip (mtime 0, no file name, so bytes are reproducible) of JSON Lines, one object per
assembly, in record-index order:

* ``index``: global record index (``shard * shard_size + position``);
* ``num_parts``: N;
* ``feasible``: bool;
* ``num_sequences``: number of complete orders, as a decimal string (exact; may exceed 2**53);
* ``assembly``: the assembly spec, :meth:`asp_gym.assembly.Assembly.to_dict` (schema ``asp_gym.assembly``);
* ``table``: the validity table, compact: ``variants`` (K, grasp-variant slots per part),
  ``reachable`` (per part an int bitmask over its K variants), ``blocked_by`` (per part K int bitmasks
  of blocking parts), ``neighbours`` (per part an int bitmask), ``first_allowed`` (per part 0/1).

Every label (feasibility, expert actions of every state, counts, sequences, failure states) is
recovered exactly by :func:`experts.search.solve_table` on the stored table; :class:`Record` does that
lazily and checks it against the stored ``feasible`` / ``num_sequences``.

Generation (how shard ``i``'s content follows from ``params`` and ``i``, atomic writes, resume) is
described in :mod:`experts.generate`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS, Assembly
from asp_gym.core import ValidityTable
from experts.errors import DatasetError, DatasetLockedError
from experts.search import Solution, solve_table

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MANIFEST",
    "DatasetError",
    "DatasetLockedError",
    "Record",
    "Dataset",
    "load_dataset",
    "read_manifest",
    "enclosing_dataset",
    "shard_is_intact",
    "record_to_json",
    "table_to_json",
    "table_from_json",
]

FORMAT_NAME = "asp_gym.expert_dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
"""File name of the manifest inside a dataset directory."""

MAX_MANIFEST_BYTES = 64 << 20
"""Largest manifest accepted [bytes] (a 20,000-assembly dataset's is ~30 KB)."""

MAX_RECORD_BYTES = 256 << 10
"""Largest decompressed shard line accepted, per record [bytes] (a 24-part record is ~5 KB); bounds the
memory a corrupt or hostile shard can make the reader allocate."""

MAX_VARIANTS = 64
"""Largest number of grasp-variant slots per part a stored table may declare."""

_SHARD_FILE = re.compile(r"shard-\d{5,}\.jsonl\.gz")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_FORMAT_FIELD = re.compile(rb'"format"\s*:\s*"' + re.escape(FORMAT_NAME.encode()) + rb'"')


# ---------------------------------------------------------------------------------------- table codec
def table_to_json(table: ValidityTable) -> dict[str, Any]:
    """The compact JSON form of a validity table (see the module docstring)."""
    n, k = table.reachable.shape
    return {
        "variants": int(k),
        "reachable": [sum(1 << j for j in range(k) if table.reachable[a, j]) for a in range(n)],
        "blocked_by": [[int(b) for b in row] for row in table.blocked_by],
        "neighbours": [int(x) for x in table.neighbours],
        "first_allowed": [int(bool(x)) for x in table.first_allowed],
    }


def table_from_json(d: dict[str, Any]) -> ValidityTable:
    """Inverse of :func:`table_to_json`.

    :raises ValueError: when a field is missing or has the wrong shape.
    """
    if not isinstance(d, dict):
        raise ValueError(f"expected an object, got {type(d).__name__}")
    for key in ("variants", "reachable", "blocked_by", "neighbours", "first_allowed"):
        if key not in d:
            raise ValueError(f"field 'table.{key}': missing")
    k = d["variants"]
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_VARIANTS:
        raise ValueError(f"field 'table.variants': {k!r} is not an integer in [1, {MAX_VARIANTS}]")
    for key in ("reachable", "blocked_by", "neighbours", "first_allowed"):
        v = d[key]
        if not isinstance(v, list) or len(v) > MAX_ASSEMBLY_PARTS:
            raise ValueError(f"field 'table.{key}': expected a list of at most {MAX_ASSEMBLY_PARTS} entries")
    n = len(d["reachable"])
    full = (1 << n) - 1
    for key in ("reachable", "neighbours", "first_allowed"):
        if len(d[key]) != n or any(isinstance(m, bool) or not isinstance(m, int) or m < 0 for m in d[key]):
            raise ValueError(f"field 'table.{key}': expected {n} non-negative integers")
    if any(m >> k for m in d["reachable"]) or any(m & ~full for m in d["neighbours"]) \
            or any(m > 1 for m in d["first_allowed"]):
        raise ValueError("field 'table': a bitmask has bits beyond the parts or variants")
    rows = d["blocked_by"]
    if len(rows) != n or any(not isinstance(r, list) or len(r) != k for r in rows) or any(
            isinstance(m, bool) or not isinstance(m, int) or m < 0 or m & ~full for r in rows for m in r):
        raise ValueError(f"field 'table.blocked_by': expected {n} lists of {k} bitmasks over the parts")
    reach = (np.array(d["reachable"], dtype=np.int64)[:, None] >> np.arange(k)) & 1 != 0
    blocked = np.array(d["blocked_by"], dtype=np.int64).reshape(n, k) if n else np.zeros((0, k), np.int64)
    return ValidityTable(
        reachable=reach.reshape(n, k),
        blocked_by=blocked,
        neighbours=np.array(d["neighbours"], dtype=np.int64),
        first_allowed=np.array(d["first_allowed"], dtype=bool),
    )


# ---------------------------------------------------------------------------------------- records
class Record:
    """One labelled assembly of a dataset. ``assembly``, ``table`` and ``solution`` are built on first
    access (and cached).

    :ivar index: global record index in the dataset.
    :ivar num_parts: number of parts.
    :ivar feasible: whether the assembly can be completed.
    :ivar num_sequences: number of complete placement orders.
    :ivar source: ``"<shard file>:<line>"`` where the record is stored.
    """

    __slots__ = ("index", "num_parts", "feasible", "num_sequences", "source", "_raw", "_text", "_assembly",
                 "_table", "_solution")

    def __init__(self, raw: dict[str, Any], source: str, text: str | None = None) -> None:
        """``raw``: the parsed JSON object; ``text``: optionally the JSON line it was parsed from. With the
        text, the record keeps only it (a string, which the cyclic garbage collector never scans: a loaded
        dataset of many records then costs nothing at every collection) and parses it again at first use."""
        self.source = source
        try:
            self.index = _field(raw, "index", int)
            self.num_parts = _field(raw, "num_parts", int)
            if not 1 <= self.num_parts <= MAX_ASSEMBLY_PARTS:
                raise ValueError(f"field 'num_parts': {self.num_parts} is not in [1, {MAX_ASSEMBLY_PARTS}]")
            self.feasible = _field(raw, "feasible", bool)
            ns = raw.get("num_sequences")
            if isinstance(ns, bool) or not isinstance(ns, (str, int)) or (
                    isinstance(ns, str) and not (ns.isascii() and ns.isdigit() and len(ns) <= 30)):
                raise ValueError(f"field 'num_sequences': expected a decimal string, got {_short(ns)}")
            self.num_sequences = int(ns)
            if self.num_sequences < 0:
                raise ValueError(f"field 'num_sequences': {self.num_sequences} is negative")
            for key in ("assembly", "table"):
                if not isinstance(raw.get(key), dict):
                    raise ValueError(f"field {key!r}: missing or not an object")
        except ValueError as exc:
            raise DatasetError(f"{source}: {exc}") from None
        self._raw: dict[str, Any] | None = None if text is not None else raw
        self._text = text
        self._assembly: Assembly | None = None
        self._table: ValidityTable | None = None
        self._solution: Solution | None = None

    @property
    def assembly(self) -> Assembly:
        if self._assembly is None:
            try:
                a = Assembly.from_dict(self._fields()["assembly"])
            except ValueError as exc:
                raise DatasetError(f"{self.source}: field 'assembly': {exc}") from None
            if a.num_parts != self.num_parts:
                raise DatasetError(f"{self.source}: field 'num_parts': {self.num_parts} but the assembly has "
                                   f"{a.num_parts} parts")
            self._assembly = a
            self._drop_parsed()
        return self._assembly

    @property
    def table(self) -> ValidityTable:
        if self._table is None:
            try:
                t = table_from_json(self._fields()["table"])
            except (ValueError, TypeError) as exc:
                raise DatasetError(f"{self.source}: field 'table': {exc}") from None
            if t.num_parts != self.num_parts:
                raise DatasetError(f"{self.source}: field 'table': {t.num_parts} parts, expected {self.num_parts}")
            self._table = t
            self._drop_parsed()
        return self._table

    @property
    def solution(self) -> Solution:
        """The exact solution, recomputed from the stored table and checked against the stored labels."""
        if self._solution is None:
            sol = solve_table(self.table)
            if sol.feasible != self.feasible or sol.num_sequences != self.num_sequences:
                raise DatasetError(
                    f"{self.source}: stored labels (feasible={self.feasible}, num_sequences="
                    f"{self.num_sequences}) disagree with the solved table (feasible={sol.feasible}, "
                    f"num_sequences={sol.num_sequences})"
                )
            self._solution = sol
        return self._solution

    def _fields(self) -> dict[str, Any]:
        """The parsed JSON object, parsed from the text at most once until both the assembly and the table are
        built (then only the text is kept)."""
        if self._raw is None:
            self._raw = json.loads(self._text)
        return self._raw

    def _drop_parsed(self) -> None:
        if self._text is not None and self._assembly is not None and self._table is not None:
            self._raw = None

    def to_json(self) -> dict[str, Any]:
        """The stored JSON object."""
        return self._raw if self._text is None else json.loads(self._text)

    def __getstate__(self):
        return {"raw": self.to_json(), "source": self.source}

    def __setstate__(self, st):
        self.__init__(st["raw"], st["source"])

    def __repr__(self) -> str:
        return (f"Record(index={self.index}, num_parts={self.num_parts}, feasible={self.feasible}, "
                f"num_sequences={self.num_sequences})")


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _field(raw: dict[str, Any], key: str, typ: type):
    v = raw.get(key)
    if typ is int and (isinstance(v, bool) or not isinstance(v, int)):
        raise ValueError(f"field {key!r}: expected an integer, got {_short(v)}")
    if typ is bool and not isinstance(v, bool):
        raise ValueError(f"field {key!r}: expected true/false, got {_short(v)}")
    return v


def _json_loads(text: str | bytes) -> Any:
    """``json.loads`` whose every failure is a ValueError with a one-line reason."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"line {exc.lineno}: invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise ValueError("invalid JSON: nested too deeply") from None
    except ValueError as exc:  # an integer longer than int() converts
        raise ValueError(f"invalid JSON: {str(exc).split(';')[0]}") from None


def record_to_json(index: int, assembly: Assembly, table: ValidityTable, sol: Solution) -> dict[str, Any]:
    """The stored JSON object of one record (one shard line; see the module docstring)."""
    return {
        "index": index,
        "num_parts": assembly.num_parts,
        "feasible": sol.feasible,
        "num_sequences": str(sol.num_sequences),
        "assembly": assembly.to_dict(),
        "table": table_to_json(table),
    }


# ---------------------------------------------------------------------------------------- dataset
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


# ---------------------------------------------------------------------------------------- loading
def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed and checked ``manifest.json`` of dataset directory ``path``.

    :raises DatasetError: when the directory or manifest is missing, not UTF-8 JSON, of another format or
        version, or lacks a field.
    """
    path = Path(path)
    mpath = path / MANIFEST
    if not path.is_dir():
        raise DatasetError(f"{path}: not a dataset directory (does not exist or is not a directory)")
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: not found (is {path} a dataset directory?)")
    try:
        size = mpath.stat().st_size
        if size > MAX_MANIFEST_BYTES:
            raise DatasetError(f"{mpath}: {size:,} bytes is larger than the {MAX_MANIFEST_BYTES:,}-byte limit of "
                               "a manifest")
        m = _json_loads(mpath.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{mpath}: not UTF-8 text (byte offset {exc.start})") from None
    except ValueError as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"{mpath}: {exc}") from None
    except OSError as exc:
        raise DatasetError(f"{mpath}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(m, dict):
        raise DatasetError(f"{mpath}: expected a JSON object")
    if m.get("format") != FORMAT_NAME:
        raise DatasetError(f"{mpath}: field 'format': {m.get('format')!r} is not {FORMAT_NAME!r}")
    if m.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{mpath}: field 'format_version': unsupported version {m.get('format_version')!r} "
            f"(this code reads version {FORMAT_VERSION})"
        )
    for key, typ in (("params", dict), ("shards", list), ("num_shards", int), ("complete", bool)):
        if not isinstance(m.get(key), typ):
            raise DatasetError(f"{mpath}: field {key!r}: missing or not a {typ.__name__}")
    if m["num_shards"] < 0 or isinstance(m["num_shards"], bool):
        raise DatasetError(f"{mpath}: field 'num_shards': {m['num_shards']!r} is not a non-negative integer")
    seen: set[int] = set()
    for j, s in enumerate(m["shards"]):
        if not isinstance(s, dict) or not all(k in s for k in ("index", "file", "num_records", "sha256")):
            raise DatasetError(f"{mpath}: field 'shards[{j}]': needs index, file, num_records and sha256")
        i, f, nr, sha = s["index"], s["file"], s["num_records"], s["sha256"]
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < m["num_shards"] or i in seen:
            raise DatasetError(f"{mpath}: field 'shards[{j}].index': {_short(i)} is not a distinct shard index "
                               f"in [0, {m['num_shards']})")
        seen.add(i)
        if not isinstance(f, str) or not _SHARD_FILE.fullmatch(f):  # a plain name: never a path out of the dir
            raise DatasetError(f"{mpath}: field 'shards[{j}].file': {_short(f)} is not a shard file name "
                               "like 'shard-00000.jsonl.gz'")
        if isinstance(nr, bool) or not isinstance(nr, int) or nr < 0:
            raise DatasetError(f"{mpath}: field 'shards[{j}].num_records': {_short(nr)} is not a non-negative "
                               "integer")
        if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
            raise DatasetError(f"{mpath}: field 'shards[{j}].sha256': {_short(sha)} is not a sha256 hex digest")
    return m


def enclosing_dataset(path: str | os.PathLike) -> Path | None:
    """The expert dataset directory ``path`` is, or lies inside (the nearest such directory or ancestor
    whose ``manifest.json`` names this format in its first 4 KiB), else None. Writers use it to refuse an
    output that would land inside a dataset (:func:`agents.checkpoint.check_output_file`)."""
    p = Path(os.fspath(path)).expanduser()
    try:
        p = p.resolve(strict=False)
    except (OSError, RuntimeError):
        p = Path(os.path.abspath(p))
    for d in (p, *p.parents):
        m = d / MANIFEST
        try:
            if m.is_file():
                with open(m, "rb") as fh:
                    if _FORMAT_FIELD.search(fh.read(4096)):
                        return d
        except OSError:
            continue
    return None


def shard_is_intact(path: str | os.PathLike, entry: dict[str, Any]) -> bool:
    """Whether the shard file of manifest entry ``entry`` exists in ``path`` with the recorded sha256."""
    fpath = Path(path) / entry["file"]
    return fpath.is_file() and _sha256(fpath.read_bytes()) == entry["sha256"]


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _read_shard(path: Path, entry: dict[str, Any], verify: bool) -> list[Record]:
    fpath = path / entry["file"]
    if not fpath.is_file():
        raise DatasetError(f"{fpath}: listed in {MANIFEST} but missing")
    data = fpath.read_bytes()
    if verify and _sha256(data) != entry["sha256"]:
        raise DatasetError(f"{fpath}: sha256 does not match {MANIFEST} (the file changed after it was written)")
    limit = MAX_RECORD_BYTES * (int(entry["num_records"]) + 1)
    try:
        text = _gunzip(data, limit).decode("utf-8")
    except (OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        raise DatasetError(f"{fpath}: not a readable gzip JSON Lines file: {exc}") from None
    except MemoryError:
        raise DatasetError(f"{fpath}: decompresses to more than {limit:,} bytes for {entry['num_records']} "
                           "records; the file is corrupt") from None
    out = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{fpath}:{lineno}"
        try:
            raw = _json_loads(line)
        except ValueError as exc:
            raise DatasetError(f"{fpath}: line {lineno}: {str(exc).removeprefix('line 1: ')}") from None
        if not isinstance(raw, dict):
            raise DatasetError(f"{fpath}: line {lineno}: expected a JSON object")
        out.append(Record(raw, where, text=line))
    if len(out) != entry["num_records"]:
        raise DatasetError(f"{fpath}: {len(out)} records, but {MANIFEST} says {entry['num_records']}")
    return out


def _gunzip(data: bytes, limit: int) -> bytes:
    """Decompress gzip ``data`` (one or more members), refusing (MemoryError) to produce more than ``limit``
    bytes; raises OSError/EOFError/zlib.error on corrupt data."""
    out = bytearray()
    while data:
        d = zlib.decompressobj(16 + zlib.MAX_WBITS)
        chunk = d.decompress(data, limit + 1 - len(out))
        out += chunk
        if len(out) > limit or d.unconsumed_tail:
            raise MemoryError
        if not d.eof:
            raise EOFError("compressed file ended before the end-of-stream marker was reached")
        data = d.unused_data.lstrip(b"\x00")
    return bytes(out)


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
        records.extend(_read_shard(path, entry, verify))
    return Dataset(records, path, m)
