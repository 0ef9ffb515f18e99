"""The JSON schema ``asp_gym.assembly`` of an :class:`~asp_gym.assembly.Assembly`: writer, reader, files.

Version 1 (the only one written)::

    {"schema": "asp_gym.assembly", "version": 1,
     "parts": [{"type": "block" | "beam" | "bracket" (or the code 0-2), "x_mm": float, "y_mm": float,
                "yaw_deg": 0 | 90 | 180 | 270 (optional, default 0)}, ...]}

``schema`` may be left out; ``version`` may not. Which versions are read, and how, is the one table
:data:`_PART_READERS` (version -> reader of the ``parts`` list); a new version adds its reader there.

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
from asp_gym.errors import InputFileError, InvalidAssemblyError
from asp_gym.files import read_text_file

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "MAX_ASSEMBLY_JSON_BYTES",
    "assembly_to_dict",
    "assembly_to_json",
    "assembly_from_dict",
    "assembly_from_json",
    "assembly_from_file",
]

SCHEMA_NAME = "asp_gym.assembly"
SCHEMA_VERSION = 1
"""The version :func:`assembly_to_dict` writes."""

MAX_ASSEMBLY_JSON_BYTES = 1 << 20
"""Longest assembly JSON text accepted [bytes] (1 MiB; a pretty-printed 24-part assembly is ~3 KB)."""

_PART_FIELDS_V1 = ("type", "x_mm", "y_mm", "yaw_deg")


def assembly_to_dict(assembly: Assembly) -> dict[str, Any]:
    """The JSON object of ``assembly`` (schema version :data:`SCHEMA_VERSION`), parts in canonical order."""
    return {
        "schema": SCHEMA_NAME,
        "version": SCHEMA_VERSION,
        "parts": [
            {"type": p.type.name.lower(), "x_mm": p.x_mm, "y_mm": p.y_mm, "yaw_deg": p.yaw_deg}
            for p in assembly.parts
        ],
    }


def assembly_to_json(assembly: Assembly, indent: int | None = None) -> str:
    """The JSON text of :func:`assembly_to_dict` (``indent`` as in :func:`json.dumps`)."""
    return json.dumps(assembly_to_dict(assembly), indent=indent)


def _parts_v1(raw: list[Any]) -> tuple[Part, ...]:
    """The parts of a version-1 ``parts`` list (already bounded to ``MAX_ASSEMBLY_PARTS`` entries)."""
    parts = []
    for i, item in enumerate(raw):
        if not isinstance(item, dict):
            raise InvalidAssemblyError(f"part {i}: expected an object, got {type(item).__name__}")
        for key in ("type", "x_mm", "y_mm"):
            if key not in item:
                raise InvalidAssemblyError(f"part {i}: field {key!r}: missing")
        unknown = set(item) - set(_PART_FIELDS_V1)
        if unknown:
            raise InvalidAssemblyError(f"part {i}: unknown field(s) {sorted(map(str, unknown))}")
        ptype = item["type"]
        if isinstance(ptype, str):
            if ptype.lower() not in _PART_TYPE_NAMES:
                raise InvalidAssemblyError(
                    f"part {i}: field 'type': unknown part type {_short(ptype)} (expected one of "
                    f"{sorted(_PART_TYPE_NAMES)})"
                )
            ptype = _PART_TYPE_NAMES[ptype.lower()]
        try:  # Part checks its fields; its message names "part", made "part i" here
            parts.append(Part(ptype, item["x_mm"], item["y_mm"], item.get("yaw_deg", 0)))
        except InvalidAssemblyError as exc:
            raise InvalidAssemblyError(f"part {i}{str(exc).removeprefix('part')}") from None
    return tuple(parts)


_PART_READERS: dict[int, Callable[[list[Any]], tuple[Part, ...]]] = {1: _parts_v1}
"""Schema version -> reader of its ``parts`` list: the versions :func:`assembly_from_dict` reads."""


def _versions_read() -> str:
    versions = sorted(_PART_READERS)
    if len(versions) == 1:
        return f"the integer {versions[0]}"
    return f"one of the integers {', '.join(map(str, versions))}"


def assembly_from_dict(data: Any) -> Assembly:
    """Build an assembly from :func:`assembly_to_dict` data (e.g. parsed JSON).

    :raises InvalidAssemblyError: on a missing, unknown or wrongly typed field, an unsupported schema
        version, more than ``MAX_ASSEMBLY_PARTS`` parts (checked before any part is read), or an
        impossible layout; parts are named by their position in ``data["parts"]``.
    """
    if not isinstance(data, dict):
        raise InvalidAssemblyError(f"assembly: expected a JSON object, got {type(data).__name__}")
    unknown = set(data) - {"schema", "version", "parts"}
    if unknown:
        raise InvalidAssemblyError(f"assembly: unknown field(s) {sorted(map(str, unknown))} (expected "
                                   "'schema', 'version' and 'parts')")
    schema = data.get("schema", SCHEMA_NAME)
    if not isinstance(schema, str) or schema != SCHEMA_NAME:
        raise InvalidAssemblyError(f"assembly: field 'schema': {_short(schema)} is not {SCHEMA_NAME!r}")
    version = data.get("version")
    if type(version) is not int or version not in _PART_READERS:
        raise InvalidAssemblyError(f"assembly: field 'version': unsupported schema version {_short(version)} "
                                   f"(this is {_versions_read()})")
    raw = data.get("parts")
    if not isinstance(raw, list):
        raise InvalidAssemblyError("assembly: field 'parts': missing or not a list")
    if len(raw) > MAX_ASSEMBLY_PARTS:
        raise InvalidAssemblyError(
            f"assembly: field 'parts': {len(raw)} parts is more than the maximum {MAX_ASSEMBLY_PARTS}"
        )
    return Assembly(_PART_READERS[version](raw))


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
