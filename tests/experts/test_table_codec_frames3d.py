"""The frames3d table in a record: JSON round trip bit for bit, malformed fields named, records of 3D
assemblies (level agreement, construction kind)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import experts
from asp_gym.core import ValidityTable
from asp_gym.generator3d import FrameGenerator
from experts.errors import DatasetError
from experts.records import Record, record_to_json
from experts.table_codec import table_from_json, table_to_json
from tests._support import frames_tables as ft


def round_trip(table):
    d = json.loads(json.dumps(table_to_json(table)))
    back = table_from_json(d)
    assert back == table and back.level == "frames3d" and back.hold_budget == table.hold_budget
    assert back.stability == table.stability
    assert back.to_arrays().keys() == table.to_arrays().keys()
    for key, value in table.to_arrays().items():
        assert np.array_equal(back.to_arrays()[key], value, equal_nan=True), key
    return d


def test_hand_built_and_random_tables_round_trip():
    for table in (ft.bridge(), ft.bridge().with_hold_budget(0), ft.cantilever(), ft.two_cantilevers()):
        round_trip(table)
    rng = np.random.default_rng(0)
    for n in range(1, 8):
        table = ft.random_table(rng, n, hold_budget=int(rng.integers(0, 3)))
        d = round_trip(table)
        assert experts.solve_table(table_from_json(d)).num_sequences == experts.solve_table(table).num_sequences


def test_flat_table_json_has_no_level():
    flat = ValidityTable(np.ones((2, 1), bool), np.zeros((2, 1), np.int64), np.array([2, 1]), np.array([1, 0], bool))
    d = table_to_json(flat)
    assert "level" not in d and set(d) == {"variants", "reachable", "blocked_by", "neighbours", "first_allowed"}
    assert table_from_json(d) == flat


@pytest.mark.parametrize("path, value, field", [
    (("level",), "flat", "table.level"),
    (("holder_blocked",), [[0]], "table.holder_blocked"),
    (("grounded",), [1, 1, 2, 0, 0], "table"),
    (("hold_budget",), -1, "table.hold_budget"),
    (("stability",), None, "table.stability"),
    (("stability", "mass"), [1.0], "table.stability.mass"),
    (("stability", "com"), [[0, 0]] * 5, "table.stability.com"),
    (("stability", "joins"), [64, 0, 0, 0, 0], "table.stability.joins"),
    (("stability", "patch_slots"), 0, "table.stability.patch_slots"),
    (("stability", "patches"), [[9, 0, 0, 0.0, 1.0, 0.0, 1.0]], "table.stability.patches"),
    (("stability", "eps_mm"), float("nan"), "table.stability.eps_mm"),
])
def test_malformed_frames_table_names_the_field(path, value, field):
    d = copy.deepcopy(table_to_json(ft.bridge()))
    target = d
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    with pytest.raises(ValueError, match=f"field '{field}"):
        table_from_json(d)


@pytest.fixture(scope="module")
def labelled():
    a, kind = FrameGenerator(min_parts=3, max_parts=4).generate_with_kind(4, np.random.default_rng(1))
    sol = experts.solve(a)
    return a, kind, sol


def test_record_of_a_3d_assembly(labelled):
    a, kind, sol = labelled
    raw = json.loads(json.dumps(record_to_json(7, a, sol.table, sol, kind=kind)))
    assert raw["assembly"]["level"] == "frames3d" and raw["table"]["level"] == "frames3d" and raw["kind"] == kind
    rec = Record(raw, "shard-00000.jsonl.gz:1", text=json.dumps(raw))
    assert rec.kind == kind and rec.assembly == a and rec.table == sol.table
    assert rec.solution.num_sequences == sol.num_sequences


def test_record_refuses_a_table_of_another_level(labelled):
    a, kind, sol = labelled
    raw = json.loads(json.dumps(record_to_json(0, a, sol.table, sol)))
    assert "kind" not in raw
    raw["table"] = table_to_json(ValidityTable(np.ones((4, 1), bool), np.zeros((4, 1), np.int64),
                                               np.zeros(4, np.int64), np.ones(4, bool)))
    with pytest.raises(DatasetError, match="a 'flat' table for a 'frames3d' assembly"):
        Record(raw, "x:1")


def _paths(d, prefix=()):
    for key, value in d.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from _paths(value, (*prefix, key))


@pytest.mark.parametrize("junk", [None, "x", -1, 1.5, True, [], [[]], [None], {"a": 1}, 2**70])
def test_any_junk_field_is_a_value_error_or_a_table(junk):
    base = table_to_json(ft.bridge())
    for path in _paths(base):
        d = copy.deepcopy(base)
        target = d
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = junk
        try:
            table = table_from_json(d)
        except ValueError:
            continue
        assert table.num_parts == 5  # junk that is still well-formed (e.g. a large hold budget) gives a table
