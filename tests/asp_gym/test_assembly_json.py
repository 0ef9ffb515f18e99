"""The assembly JSON schema (asp_gym/assembly_json.py): round trips, strict fields, hostile text, files, and
the one table of versions read."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import t_joint_with_bracket
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym import (
    MAX_ASSEMBLY_PARTS,
    Assembly,
    AssemblyGenerator,
    InvalidAssemblyError,
    Part,
    PartType,
    assembly_json,
)
from asp_gym.assembly_json import (
    SCHEMA_VERSION,
    assembly_from_dict,
    assembly_from_json,
    assembly_to_dict,
    assembly_to_json,
)


def test_json_round_trip():
    a = t_joint_with_bracket()
    text = a.to_json()
    assert json.loads(text)["version"] == 1
    assert Assembly.from_json(text) == a


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 15))
def test_generated_assemblies_round_trip(seed, n):
    a = AssemblyGenerator(min_parts=n, max_parts=n).sample(np.random.default_rng(seed))
    assert a.num_parts == n
    assert Assembly.from_json(a.to_json()) == a


def _bad(parts):
    return json.dumps({"schema": "asp_gym.assembly", "version": 1, "parts": parts})


GOOD = {"type": "long_profile", "x_mm": 500, "y_mm": 0, "yaw_deg": 0}


@pytest.mark.parametrize(
    "text, fragments",
    [
        (_bad([GOOD, dict(GOOD, type="hex_nut", y_mm=20)]), ["part 1", "'type'", "hex_nut"]),
        (_bad([GOOD, dict(GOOD, y_mm=10)]), ["part 1", "overlaps part 0"]),
        (_bad([GOOD, dict(GOOD, y_mm=20, yaw_deg=45)]), ["part 1", "'yaw_deg'", "multiple of 90"]),
        (_bad([]), ["'parts'", "at least one"]),
        (_bad([dict(GOOD, x_mm=500 + 200 * i) for i in range(MAX_ASSEMBLY_PARTS + 1)]), ["more than the maximum"]),
        ("{not json", ["malformed JSON"]),
        (_bad([GOOD, dict(GOOD, y_mm=300)]), ["part 1", "touches no other part"]),
        (_bad([dict(GOOD, x_mm=1500)]), ["part 0", "'x_mm'", "leaves the table"]),
        (_bad([dict(GOOD, x_mm=50)]), ["part 0", "robot base"]),
        (_bad([dict(GOOD, x_mm="far")]), ["part 0", "'x_mm'", "not a number"]),
        (_bad([{"type": "long_profile", "y_mm": 0}]), ["part 0", "'x_mm'", "missing"]),
        (json.dumps({"version": 7, "parts": [GOOD]}), ["'version'", "7"]),
        (json.dumps([1, 2]), ["JSON object"]),
    ],
)
def test_bad_input_names_part_and_field(text, fragments):
    with pytest.raises(InvalidAssemblyError) as exc:
        Assembly.from_json(text)
    assert isinstance(exc.value, ValueError)
    for f in fragments:
        assert f in str(exc.value), (f, str(exc.value))


def _doc(parts, **top) -> dict:
    return {"schema": "asp_gym.assembly", "version": 1, "parts": parts, **top}


@pytest.mark.parametrize(("change", "fragments"), [
    ({"type": True}, ["part 0", "'type'", "unknown part type True"]),
    ({"type": 1.0}, ["part 0", "'type'", "unknown part type 1.0"]),
    ({"type": 3}, ["part 0", "'type'", "unknown part type 3"]),
    ({"yaw_deg": 1e300}, ["part 0", "'yaw_deg'", "not a multiple of 90 in [-360, 360]"]),
    ({"yaw_deg": 450}, ["part 0", "'yaw_deg'"]),
    ({"yaw_deg": True}, ["part 0", "'yaw_deg'", "not a number"]),
    ({"x_mm": 10 ** 400}, ["part 0", "'x_mm'", "not finite"]),
    ({"x_mm": float("inf")}, ["part 0", "'x_mm'", "not finite"]),
])
def test_wrongly_typed_fields_are_refused(change, fragments):
    # issue 10: "type": true / 1.0 and "yaw_deg": 1e300 were accepted
    with pytest.raises(InvalidAssemblyError) as exc:
        Assembly.from_dict(_doc([dict(GOOD, **change)]))
    for f in fragments:
        assert f in str(exc.value), (f, str(exc.value))


@pytest.mark.parametrize(("doc", "fragment"), [
    (_doc([GOOD], version=True), "field 'version': unsupported schema version True"),
    (_doc([GOOD], version=1.0), "field 'version': unsupported schema version 1.0"),
    (_doc([GOOD], extra=1), "unknown field(s) ['extra']"),
    (_doc([GOOD], schema=["asp_gym.assembly"]), "field 'schema'"),
    (_doc([GOOD] * (MAX_ASSEMBLY_PARTS + 1)), f"{MAX_ASSEMBLY_PARTS + 1} parts is more than the maximum"),
])
def test_top_level_fields_are_strict(doc, fragment):
    with pytest.raises(InvalidAssemblyError) as exc:
        Assembly.from_dict(doc)
    assert fragment in str(exc.value)


@pytest.mark.parametrize(("text", "fragment"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"version": ' + "1" * 5000 + "}", "Exceeds the limit (4300 digits) for integer string conversion"),
    (" " * (1 << 20) + "{}", "more than the limit of 1,048,576"),
    (b"\xff{}", "not UTF-8"),
    (12, "expected JSON text"),
])
def test_hostile_json_gives_one_clear_error(text, fragment):
    # issue 10: deep nesting gave a RecursionError traceback, a 5,000-digit integer a plain ValueError
    with pytest.raises(InvalidAssemblyError) as exc:
        Assembly.from_json(text)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_from_file_names_the_file(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps(_doc([dict(GOOD, yaw_deg=45)])))
    with pytest.raises(InvalidAssemblyError, match=rf"^{path}: part 0: field 'yaw_deg'"):
        Assembly.from_file(path)
    path.write_text(t_joint_with_bracket().to_json(indent=2))
    assert Assembly.from_file(path) == t_joint_with_bracket()


def test_the_writer_gives_the_documented_form():
    a = Assembly((Part(PartType.LONG_PROFILE, 500, 0, 90),))
    assert assembly_to_dict(a) == {"schema": "asp_gym.assembly", "version": SCHEMA_VERSION,
                                   "parts": [{"type": "long_profile", "x_mm": 500.0, "y_mm": 0.0, "yaw_deg": 90}]}
    assert a.to_dict() == assembly_to_dict(a) and a.to_json(indent=1) == assembly_to_json(a, indent=1)
    assert assembly_from_json(assembly_to_json(a)) == a == Assembly.from_dict(assembly_to_dict(a))


def test_versions_are_dispatched_by_the_one_reader_table(monkeypatch):
    doc = _doc([GOOD])
    seen = []

    def v3(data):
        seen.append(data["parts"])
        return assembly_json._read_v1(dict(data, version=1))

    with pytest.raises(InvalidAssemblyError, match=r"unsupported schema version 3 \(this is one of the integers 1, 2\)$"):
        assembly_from_dict(dict(doc, version=3))
    monkeypatch.setitem(assembly_json._READERS, 3, v3)
    assert assembly_from_dict(dict(doc, version=3)) == assembly_from_dict(doc) and seen == [[GOOD]]
    with pytest.raises(InvalidAssemblyError, match=r"version 4 \(this is one of the integers 1, 2, 3\)$"):
        Assembly.from_dict(dict(doc, version=4))