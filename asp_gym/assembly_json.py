"""The JSON schema ``asp_gym.assembly``: writer, reader, files, for both levels.

Version 1, the flat level (:class:`~asp_gym.assembly.Assembly`, written for every flat assembly)::

    {"schema": "asp_gym.assembly", "version": 1,
     "parts": [{"type": "short_profile" | "long_profile" | "angle_bracket" (or the code 0-2),
                "x_mm": float, "y_mm": float, "yaw_deg": 0 | 90 | 180 | 270 (optional, default 0)}, ...]}

Version 2, the 3D level (:class:`~asp_gym.assembly3d.Assembly3D`): adds z and the orientation, and names the
level::

    {"schema": "asp_gym.assembly", "version": 2, "level": "frames3d",
     "parts": [{"type": one of the above or "post" | "medium_profile" (or the code 0-4),
                "x_mm": float, "y_mm": float, "z_mm": float,
                "rot": [rx, ry, rz] (quarter turns about x, then y, then z; optional, default [0, 0, 0])}, ...]}

A version-1 file loads as a flat assembly exactly as before. ``schema`` may be left out; ``version`` may not;
``level`` may be left out of version 2 (it is the only level version 2 holds). Which versions are read, and
how, is the one table :data:`_READERS` (version -> reader of the whole object); a new version adds its
reader there.

Input is bounded before it is parsed: a JSON text longer than :data:`MAX_ASSEMBLY_JSON_BYTES` or holding
more than :data:`~asp_gym.assembly.MAX_ASSEMBLY_PARTS` parts is refused first, and nesting too deep for
the parser or a number too long to convert gives an :class:`~asp_gym.errors.InvalidAssemblyError` like
any other flaw. Parts are named by their position in ``parts`` (see :mod:`asp_gym.assembly`).

:class:`~asp_gym.assembly.Assembly` exposes these as ``to_dict`` / ``to_json`` / ``from_dict`` /
``from_json`` / ``from_file``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

# the part-type names and the value abbreviation of the model's own messages
from asp_gym.assembly import _PART_TYPE_NAMES, MAX_ASSEMBLY_PARTS, Assembly, Part, _short
from asp_gym.assembly3d import FRAME_PART_TYPE_NAMES, Assembly3D, Part3D
from asp_gym.errors import InputFileError, InvalidAssemblyError
from asp_gym.files import read_text_file

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "SCHEMA_VERSION_3D",
    "MAX_ASSEMBLY_JSON_BYTES",
    "assembly_to_dict",
    "assembly_to_json",
    "assembly_from_dict",
    "assembly_from_json",
    "assembly_from_file",
]

SCHEMA_NAME = "asp_gym.assembly"
SCHEMA_VERSION = 1
"""The version :func:`assembly_to_dict` writes for a flat assembly."""

SCHEMA_VERSION_3D = 2
"""The version :func:`assembly_to_dict` writes for a 3D assembly."""

MAX_ASSEMBLY_JSON_BYTES = 1 << 20
"""Longest assembly JSON text accepted [bytes] (1 MiB; a pretty-printed 24-part assembly is ~3 KB)."""

_PART_FIELDS_V1 = ("type", "x_mm", "y_mm", "yaw_deg")
_PART_FIELDS_V2 = ("type", "x_mm", "y_mm", "z_mm", "rot")


def assembly_to_dict(assembly: Assembly | Assembly3D) -> dict[str, Any]:
    """The JSON object of ``assembly``, parts in canonical order: schema version :data:`SCHEMA_VERSION` for a
    flat assembly, :data:`SCHEMA_VERSION_3D` for a 3D one."""
    if isinstance(assembly, Assembly3D):
        return {
            "schema": SCHEMA_NAME,
            "version": SCHEMA_VERSION_3D,
            "level": assembly.level,
            "parts": [{"type": p.type.name.lower(), "x_mm": p.x_mm, "y_mm": p.y_mm, "z_mm": p.z_mm,
                       "rot": list(p.rot)} for p in assembly.parts],
        }
    return {
        "schema": SCHEMA_NAME,
        "version": SCHEMA_VERSION,
        "parts": [
            {"type": p.type.name.lower(), "x_mm": p.x_mm, "y_mm": p.y_mm, "yaw_deg": p.yaw_deg}
            for p in assembly.parts
        ],
    }


def assembly_to_json(assembly: Assembly | Assembly3D, indent: int | None = None) -> str:
    """The JSON text of :func:`assembly_to_dict` (``indent`` as in :func:`json.dumps`)."""
    return json.dumps(assembly_to_dict(assembly), indent=indent)


def _part_items(raw: list[Any], fields: tuple[str, ...], required: tuple[str, ...],
                names: dict[str, Any]):
    """``(index, item, type)`` of each entry of a ``parts`` list, its keys and type name checked."""
    for i, item in enumerate(raw):
        if not isinstance(item, dict):
            raise InvalidAssemblyError(f"part {i}: expected an object, got {type(item).__name__}")
        for key in required:
            if key not in item:
                raise InvalidAssemblyError(f"part {i}: field {key!r}: missing")
        unknown = set(item) - set(fields)
        if unknown:
            raise InvalidAssemblyError(f"part {i}: unknown field(s) {sorted(map(str, unknown))}")
        ptype = item["type"]
        if isinstance(ptype, str):
            if ptype.lower() not in names:
                raise InvalidAssemblyError(
                    f"part {i}: field 'type': unknown part type {_short(ptype)} (expected one of "
                    f"{sorted(names)})"
                )
            ptype = names[ptype.lower()]
        yield i, item, ptype


def _renamed(exc: InvalidAssemblyError, i: int) -> InvalidAssemblyError:
    """A part's own message ("part: ...") as "part i: ..."."""
    return InvalidAssemblyError(f"part {i}{str(exc).removeprefix('part')}")


def _parts_v1(raw: list[Any]) -> tuple[Part, ...]:
    """The parts of a version-1 ``parts`` list (already bounded to ``MAX_ASSEMBLY_PARTS`` entries)."""
    parts = []
    for i, item, ptype in _part_items(raw, _PART_FIELDS_V1, ("type", "x_mm", "y_mm"), _PART_TYPE_NAMES):
        try:  # Part checks its fields; its message names "part", made "part i" here
            parts.append(Part(ptype, item["x_mm"], item["y_mm"], item.get("yaw_deg", 0)))
        except InvalidAssemblyError as exc:
            raise _renamed(exc, i) from None
    return tuple(parts)


def _parts_v2(raw: list[Any]) -> tuple[Part3D, ...]:
    """The parts of a version-2 ``parts`` list."""
    parts = []
    for i, item, ptype in _part_items(raw, _PART_FIELDS_V2, ("type", "x_mm", "y_mm", "z_mm"),
                                      FRAME_PART_TYPE_NAMES):
        try:
            parts.append(Part3D(ptype, item["x_mm"], item["y_mm"], item["z_mm"], item.get("rot", (0, 0, 0))))
        except InvalidAssemblyError as exc:
            raise _renamed(exc, i) from None
    return tuple(parts)


def _read_v1(data: dict[str, Any]) -> Assembly:
    _only_fields(data, ("schema", "version", "parts"))
    return Assembly(_parts_v1(_bounded_parts(data)))


def _read_v2(data: dict[str, Any]) -> Assembly3D:
    _only_fields(data, ("schema", "version", "level", "parts"))
    level = data.get("level", Assembly3D.level)
    if level != Assembly3D.level:
        raise InvalidAssemblyError(f"assembly: field 'level': {_short(level)} is not a level of schema version 2 "
                                   f"(expected {Assembly3D.level!r}; flat assemblies are version 1)")
    return Assembly3D(_parts_v2(_bounded_parts(data)))


def _only_fields(data: dict[str, Any], allowed: tuple[str, ...]) -> None:
    unknown = set(data) - set(allowed)
    if unknown:
        expected = ", ".join(repr(a) for a in allowed[:-1]) + f" and {allowed[-1]!r}"
        raise InvalidAssemblyError(f"assembly: unknown field(s) {sorted(map(str, unknown))} (expected "
                                   f"{expected})")


def _bounded_parts(data: dict[str, Any]) -> list[Any]:
    raw = data.get("parts")
    if not isinstance(raw, list):
        raise InvalidAssemblyError("assembly: field 'parts': missing or not a list")
    if len(raw) > MAX_ASSEMBLY_PARTS:
        raise InvalidAssemblyError(
            f"assembly: field 'parts': {len(raw)} parts is more than the maximum {MAX_ASSEMBLY_PARTS}"
        )
    return raw


_READERS: dict[int, Callable[[dict[str, Any]], Assembly | Assembly3D]] = {1: _read_v1, 2: _read_v2}
"""Schema version -> reader of the whole object: the versions :func:`assembly_from_dict` reads."""


def _versions_read() -> str:
    versions = sorted(_READERS)
    if len(versions) == 1:
        return f"the integer {versions[0]}"
    return f"one of the integers {', '.join(map(str, versions))}"


def assembly_from_dict(data: Any) -> Assembly | Assembly3D:
    """Build an assembly from :func:`assembly_to_dict` data (e.g. parsed JSON): a flat
    :class:`~asp_gym.assembly.Assembly` for version 1, an :class:`~asp_gym.assembly3d.Assembly3D` for version 2.

    :raises InvalidAssemblyError: on a missing, unknown or wrongly typed field, an unsupported schema
        version, more than ``MAX_ASSEMBLY_PARTS`` parts (checked before any part is read), or an
        impossible layout; parts are named by their position in ``data["parts"]``.
    """
    if not isinstance(data, dict):
        raise InvalidAssemblyError(f"assembly: expected a JSON object, got {type(data).__name__}")
    _only_fields(data, ("schema", "version", "level", "parts"))
    schema = data.get("schema", SCHEMA_NAME)
    if not isinstance(schema, str) or schema != SCHEMA_NAME:
        raise InvalidAssemblyError(f"assembly: field 'schema': {_short(schema)} is not {SCHEMA_NAME!r}")
    version = data.get("version")
    if type(version) is not int or version not in _READERS:
        raise InvalidAssemblyError(f"assembly: field 'version': unsupported schema version {_short(version)} "
                                   f"(this is {_versions_read()})")
    return _READERS[version](data)


def assembly_from_json(text: str | bytes) -> Assembly:
    """Parse JSON text written by :func:`assembly_to_json`.

    :raises InvalidAssemblyError: on text longer than ``MAX_ASSEMBLY_JSON_BYTES`` (before parsing),
        malformed JSON (including nesting too deep to parse and numbers too long to convert), or any
        invalid field (the message says where).
    """
    if not isinstance(text, (str, bytes, bytearray)):
        raise InvalidAssemblyError(f"assembly: expected JSON text (str or bytes), got {type(text).__name__}")
    if len(text) > MAX_ASSEMBLY_JSON_BYTES:
        raise InvalidAssemblyError(f"assembly: {len(text):,} characters of JSON is more than the limit of "
                                   f"{MAX_ASSEMBLY_JSON_BYTES:,} (an assembly has at most {MAX_ASSEMBLY_PARTS} "
                                   "parts)")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidAssemblyError(f"assembly: malformed JSON: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InvalidAssemblyError(f"assembly: not UTF-8 text (byte offset {exc.start})") from None
    except RecursionError:
        raise InvalidAssemblyError("assembly: malformed JSON: nested too deeply to parse (an assembly is "
                                   "an object holding a list of flat part objects)") from None
    except ValueError as exc:  # e.g. an integer with more digits than int() converts
        raise InvalidAssemblyError(f"assembly: malformed JSON: {str(exc).split(';')[0]}") from None
    return assembly_from_dict(data)


def assembly_from_file(path: str | os.PathLike) -> Assembly:
    """Read an assembly JSON file.

    :raises InvalidAssemblyError: when the file is missing, a directory, larger than
        ``MAX_ASSEMBLY_JSON_BYTES`` (refused before reading), not UTF-8, or not a valid assembly; the
        message starts with the file name.
    """
    try:
        return assembly_from_json(read_text_file(path, "an assembly JSON file", MAX_ASSEMBLY_JSON_BYTES))
    except (InputFileError, InvalidAssemblyError) as exc:
        msg = str(exc)
        raise InvalidAssemblyError(msg if msg.startswith(os.fspath(path)) else f"{os.fspath(path)}: {msg}") from None
