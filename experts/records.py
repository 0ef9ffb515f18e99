"""One record of an expert dataset (a labelled assembly, one shard line; see :mod:`experts.dataset_format`):
:class:`Record`, built lazily from the stored JSON, and :func:`record_to_json`, its writer."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from asp_gym.assembly import MAX_ASSEMBLY_PARTS, Assembly
from asp_gym.core import ValidityTable
from experts.dataset_format import short
from experts.errors import DatasetError
from experts.search import Solution, solve_table
from experts.table_codec import table_from_json, table_to_json

if TYPE_CHECKING:  # pragma: no cover
    from asp_gym.assembly3d import Assembly3D
    from asp_gym.core3d import FramesValidityTable

__all__ = ["Record", "record_to_json"]


class Record:
    """One labelled assembly of a dataset. ``assembly``, ``table`` and ``solution`` are built on first
    access (and cached).

    :ivar index: global record index in the dataset.
    :ivar num_parts: number of parts.
    :ivar feasible: whether the assembly can be completed.
    :ivar num_sequences: number of complete placement orders.
    :ivar source: ``"<shard file>:<line>"`` where the record is stored.
    :ivar kind: the generator's construction kind of a ``frames3d`` assembly (e.g. ``"portal"``); None on the
        flat level.

    ``assembly`` is an :class:`~asp_gym.assembly.Assembly` or an :class:`~asp_gym.assembly3d.Assembly3D`, and
    ``table`` a :class:`~asp_gym.core.ValidityTable` or a :class:`~asp_gym.core3d.FramesValidityTable`, by the
    record's level (both must agree).
    """

    __slots__ = ("index", "num_parts", "feasible", "num_sequences", "source", "kind", "_raw", "_text", "_assembly",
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
                raise ValueError(f"field 'num_sequences': expected a decimal string, got {short(ns)}")
            self.num_sequences = int(ns)
            if self.num_sequences < 0:
                raise ValueError(f"field 'num_sequences': {self.num_sequences} is negative")
            for key in ("assembly", "table"):
                if not isinstance(raw.get(key), dict):
                    raise ValueError(f"field {key!r}: missing or not an object")
            level = raw["assembly"].get("level", "flat")
            if raw["table"].get("level", "flat") != level:
                raise ValueError(f"field 'table': a {raw['table'].get('level', 'flat')!r} table for a {level!r} "
                                 "assembly")
            self.kind = raw.get("kind")
            if self.kind is not None and not isinstance(self.kind, str):
                raise ValueError(f"field 'kind': expected a string, got {short(self.kind)}")
        except ValueError as exc:
            raise DatasetError(f"{source}: {exc}") from None
        self._raw: dict[str, Any] | None = None if text is not None else raw
        self._text = text
        self._assembly: Assembly | Assembly3D | None = None
        self._table: ValidityTable | FramesValidityTable | None = None
        self._solution: Solution | None = None

    @property
    def assembly(self) -> Assembly | Assembly3D:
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
    def table(self) -> ValidityTable | FramesValidityTable:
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


def _field(raw: dict[str, Any], key: str, typ: type):
    v = raw.get(key)
    if typ is int and (isinstance(v, bool) or not isinstance(v, int)):
        raise ValueError(f"field {key!r}: expected an integer, got {short(v)}")
    if typ is bool and not isinstance(v, bool):
        raise ValueError(f"field {key!r}: expected true/false, got {short(v)}")
    return v


def record_to_json(index: int, assembly: Assembly | Assembly3D, table: ValidityTable | FramesValidityTable,
                   sol: Solution, kind: str | None = None) -> dict[str, Any]:
    """The stored JSON object of one record (one shard line; see :mod:`experts.dataset_format`); ``kind``, the
    generator's construction kind, is stored when given (frames3d)."""
    out = {
        "index": index,
        "num_parts": assembly.num_parts,
        "feasible": sol.feasible,
        "num_sequences": str(sol.num_sequences),
        "assembly": assembly.to_dict(),
        "table": table_to_json(table),
    }
    if kind is not None:
        out["kind"] = kind
    return out
