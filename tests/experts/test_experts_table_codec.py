"""The compact JSON form of a validity table (experts/table_codec.py): round trip, a known value, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from asp_gym.core import ValidityTable
from experts import load_dataset
from experts.table_codec import table_from_json, table_to_json


def test_table_codec_round_trip(reference):
    r = load_dataset(reference)[0]
    assert table_from_json(table_to_json(r.table)) == r.table
    assert json.loads(json.dumps(table_to_json(r.table))) == r.to_json()["table"]


def _two_parts() -> ValidityTable:
    return ValidityTable(reachable=np.array([[True, False], [True, True]]),
                         blocked_by=np.array([[0b10, 0], [0, 0b01]], dtype=np.int64),
                         neighbours=np.array([0b10, 0b01], dtype=np.int64), first_allowed=np.array([True, False]))


def test_a_hand_built_table_has_the_documented_form():
    d = table_to_json(_two_parts())
    assert d == {"variants": 2, "reachable": [0b01, 0b11], "blocked_by": [[2, 0], [0, 1]], "neighbours": [2, 1],
                 "first_allowed": [1, 0]}
    assert table_from_json(d) == _two_parts()


@pytest.mark.parametrize(("change", "match"), [
    (lambda d: d.pop("neighbours"), r"'table.neighbours': missing"),
    (lambda d: d.update(variants=0), r"'table.variants': 0 is not an integer in \[1, 64\]"),
    (lambda d: d.update(variants=True), r"'table.variants'"),
    (lambda d: d.update(reachable=[0b100, 0b11]), "bits beyond the parts or variants"),
    (lambda d: d.update(neighbours=[0b110, 1]), "bits beyond the parts or variants"),
    (lambda d: d.update(first_allowed=[1, -1]), r"'table.first_allowed': expected 2 non-negative integers"),
    (lambda d: d.update(blocked_by=[[2], [0, 1]]), r"'table.blocked_by': expected 2 lists of 2 bitmasks"),
])
def test_a_malformed_table_is_a_value_error_naming_the_field(change, match):
    d = json.loads(json.dumps(table_to_json(_two_parts())))
    change(d)
    with pytest.raises(ValueError, match=match):
        table_from_json(d)
