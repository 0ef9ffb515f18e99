"""Hypothesis strategies and profiles of the fuzz suite (tests/fuzz/): hostile inputs for every entry point
that takes outside data -- assembly JSON (valid and corrupted), env actions of any type, dataset bytes and
checkpoint bytes.

Profiles: ``fuzz-ci`` (the default; bounded and derandomized, so CI runs the same examples every time)
and ``fuzz-deep`` (many more random examples; ``make fuzz``). Pick one with ``ASP_GYM_FUZZ_PROFILE``;
``ASP_GYM_FUZZ_EXAMPLES`` replaces the profile's base example count (each test scales it). The profiles
apply only to the tests decorated with :func:`fuzz_settings`, never to the rest of the suite.
"""

from __future__ import annotations

import json
import math
import os
import string
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from asp_gym import Assembly, AssemblyGenerator

__all__ = ["fuzz_settings", "valid_assembly_json", "corrupted_assembly_json", "json_values", "any_action",
           "mutated_bytes", "PROFILE", "HOSTILE_FLAG_TEXTS", "hostile_flag_text", "hostile_field_value"]

_COMMON = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                                     HealthCheck.data_too_large])
settings.register_profile("fuzz-ci", max_examples=100, derandomize=True, database=None, **_COMMON)
settings.register_profile("fuzz-deep", max_examples=5000, **_COMMON)
PROFILE = os.environ.get("ASP_GYM_FUZZ_PROFILE", "fuzz-ci")


def fuzz_settings(scale: float = 1.0) -> settings:
    """The active fuzz profile with ``scale`` times its example count (cheap targets get more)."""
    base = settings.get_profile(PROFILE)
    count = int(os.environ.get("ASP_GYM_FUZZ_EXAMPLES", base.max_examples))
    return settings(base, max_examples=max(1, int(count * scale)))


# --------------------------------------------------------------------------------------- numbers
HOSTILE_FLAG_TEXTS = ("nan", "inf", "-inf", "1e9", "1e10", "1000000000", "10000000000", "-1", "0", "1.5", "True",
                      "x", "", "none")
"""Values a user may type for a numeric command-line flag: not numbers, not finite, huge, negative, fractional."""
hostile_flag_text = st.sampled_from(HOSTILE_FLAG_TEXTS) | st.integers(-2, 2 ** 40).map(str) | st.floats().map(repr)
"""A hostile value for a numeric flag, as typed (the fixed list, any integer up to 2**40, any float)."""
hostile_field_value = st.sampled_from([math.nan, math.inf, -math.inf, 1e9, 1e10, 10 ** 9, 10 ** 10, 2 ** 40, -1, 0,
                                       1.5, True, False, "x", "1", None, [], {}, 16384]) | st.integers() | st.floats()
"""A hostile value for a numeric config field stored in a checkpoint (any JSON-ish scalar, huge counts)."""


# --------------------------------------------------------------------------------------- JSON
_scalars = (st.none() | st.booleans() | st.integers() | st.integers(min_value=-(10 ** 400), max_value=10 ** 400)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20))
json_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)
"""Any value ``json.dumps`` writes (NaN and Infinity included, as Python's json module does)."""


_POOL: list[Assembly] = []


def _pool() -> list[Assembly]:
    """72 generated assemblies (1-12 parts, 6 seeds each), made once: generating per example would cost
    more than the checks being fuzzed."""
    if not _POOL:
        for n in range(1, 13):
            gen = AssemblyGenerator(min_parts=n, max_parts=n)
            _POOL.extend(gen.generate(n, np.random.default_rng(seed)) for seed in range(6))
    return _POOL


@st.composite
def valid_assemblies(draw) -> Assembly:
    """Generated assemblies (1-12 parts), mirrored/rotated in place."""
    a = draw(st.sampled_from(_pool()))
    turns, mirror = draw(st.integers(0, 3)), draw(st.booleans())
    if turns or mirror:
        try:
            a = a.transformed(turns, mirror)
        except ValueError:  # the turned layout leaves the table or meets a robot base: keep the original
            pass
    return a


@st.composite
def valid_assembly_json(draw) -> tuple[Assembly, str]:
    """``(assembly, JSON text)``: every spelling the format allows -- any part order, type names in any case
    or integer codes, integer or float coordinates, equivalent yaws (-360..360), optional schema and
    yaw fields, any key order and indentation."""
    a = draw(valid_assemblies())
    parts = []
    for p in draw(st.permutations(a.parts)):
        d: dict[str, Any] = {}
        d["type"] = draw(st.sampled_from([p.type.name.lower(), p.type.name.upper(), p.type.name.title(),
                                          int(p.type)]))
        for key, v in (("x_mm", p.x_mm), ("y_mm", p.y_mm)):
            d[key] = int(v) if v.is_integer() and draw(st.booleans()) else v
        yaws = [y for y in (p.yaw_deg, p.yaw_deg - 360, p.yaw_deg + 360) if -360 <= y <= 360]
        yaw = draw(st.sampled_from(yaws))
        if yaw != 0 or draw(st.booleans()):
            d["yaw_deg"] = float(yaw) if draw(st.booleans()) else yaw
        keys = draw(st.permutations(list(d)))
        parts.append({k: d[k] for k in keys})
    doc: dict[str, Any] = {"version": 1, "parts": parts}
    if draw(st.booleans()):
        doc["schema"] = "asp_gym.assembly"
    doc = {k: doc[k] for k in draw(st.permutations(list(doc)))}
    text = json.dumps(doc, indent=draw(st.sampled_from([None, 0, 2])))
    return a, text


def _set_path(doc: Any, path: list, value: Any) -> Any:
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(doc, dict) and head in doc:
        return {**doc, head: _set_path(doc[head], rest, value)}
    if isinstance(doc, list) and isinstance(head, int) and 0 <= head < len(doc):
        return [*doc[:head], _set_path(doc[head], rest, value), *doc[head + 1:]]
    return doc


def _paths(doc: Any, prefix=()) -> list[list]:
    out = [list(prefix)]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def corrupted_assembly_json(draw) -> str | bytes:
    """Valid assembly JSON after one hostile edit: a field replaced by any JSON value, deleted or added, a
    part duplicated or moved onto another, the text truncated or its bytes flipped, deep nesting, huge
    numbers, non-UTF-8 bytes, or a huge document."""
    _, text = draw(valid_assembly_json())
    doc = json.loads(text)
    kind = draw(st.sampled_from(["replace", "delete", "add", "duplicate", "collide", "truncate", "flip", "nest",
                                 "bignum", "latin1", "many_parts", "padding"]))
    if kind == "replace":
        path = draw(st.sampled_from(_paths(doc)))
        return json.dumps(_set_path(doc, path, draw(json_values)))
    if kind == "delete":
        path = draw(st.sampled_from(_paths(doc)[1:]))
        parent = _paths_get(doc, path[:-1])
        if isinstance(parent, dict):
            parent.pop(path[-1], None)
        elif isinstance(parent, list) and parent:
            parent.pop(path[-1])
        return json.dumps(doc)
    if kind == "add":
        path = draw(st.sampled_from(_paths(doc)))
        target = _paths_get(doc, path)
        if isinstance(target, dict):
            target[draw(st.text(max_size=8))] = draw(json_values)
        elif isinstance(target, list):
            target.append(draw(json_values))
        return json.dumps(doc)
    if kind == "duplicate":
        doc["parts"].append(dict(draw(st.sampled_from(doc["parts"]))))
        return json.dumps(doc)
    if kind == "collide" and len(doc["parts"]) > 1:
        i, j = draw(st.permutations(range(len(doc["parts"]))))[:2]
        doc["parts"][i]["x_mm"] = doc["parts"][j]["x_mm"] + draw(st.integers(-30, 30))
        doc["parts"][i]["y_mm"] = doc["parts"][j]["y_mm"] + draw(st.integers(-30, 30))
        return json.dumps(doc)
    data = text.encode("utf-8")
    if kind == "truncate":
        return data[: draw(st.integers(0, max(0, len(data) - 1)))]
    if kind == "flip":
        return draw(mutated_bytes(data, max_edits=4))
    if kind == "nest":
        depth = draw(st.sampled_from([10, 1000, 100_000]))
        return json.dumps({**doc, "parts": "@"}).replace('"@"', "[" * depth + "]" * depth)
    if kind == "bignum":
        digits = draw(st.sampled_from([20, 400, 5000]))
        return text.replace('"version": 1', f'"version": {"9" * digits}', 1).replace('"x_mm": ', '"x_mm": 1' + "0" * digits, 1)
    if kind == "latin1":
        return data + "é".encode("latin-1")
    if kind == "many_parts":
        doc["parts"] = doc["parts"] * (30 // len(doc["parts"]) + 1)
        return json.dumps(doc)
    if kind == "padding":
        return " " * draw(st.sampled_from([10, (1 << 20) + 1])) + text
    return text


def _paths_get(doc: Any, path: list) -> Any:
    for key in path:
        doc = doc[key]
    return doc


# --------------------------------------------------------------------------------------- actions
_printable = st.text(string.printable, max_size=6)
any_action = st.one_of(
    st.integers(-(2 ** 70), 2 ** 70),
    st.integers(-3, 10),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    _printable,
    st.binary(max_size=4),
    st.complex_numbers(max_magnitude=10),
    st.lists(st.integers(0, 3), max_size=3),
    st.tuples(st.integers(0, 3)),
    st.sampled_from([np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64, np.float16,
                     np.float32, np.float64, np.bool_, np.complex64]).flatmap(
        lambda t: st.integers(0, 10).map(lambda v: t(v))),
    st.sampled_from([np.int64, np.int8, np.uint8, np.float64, np.bool_, np.object_, np.str_]).flatmap(
        lambda t: st.sampled_from([(), (1,), (2,), (1, 1), (0,)]).map(
            lambda shape: np.zeros(shape, dtype=t) if t is not np.str_ else np.full(shape, "1"))),
)
"""Anything a caller might pass to ``env.step``: integers of any size, numpy scalars and arrays of any dtype
and shape, floats (NaN too), bools, strings, bytes, containers, None."""


# --------------------------------------------------------------------------------------- bytes
@st.composite
def mutated_bytes(draw, data: bytes, max_edits: int = 8) -> bytes:
    """``data`` after up to ``max_edits`` byte flips, insertions or deletions, then maybe truncated or
    extended."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, max_edits))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "zero"]))
        pos = draw(st.integers(0, max(0, len(out) - 1)))
        if op == "flip" and out:
            out[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            out[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete" and out:
            del out[pos: pos + draw(st.integers(1, 16))]
        elif op == "zero" and out:
            n = draw(st.integers(1, 64))
            out[pos: pos + n] = bytes(len(out[pos: pos + n]))
    tail = draw(st.sampled_from(["keep", "truncate", "extend"]))
    if tail == "truncate" and out:
        out = out[: draw(st.integers(0, len(out) - 1))]
    elif tail == "extend":
        out += draw(st.binary(max_size=32))
    return bytes(out)
