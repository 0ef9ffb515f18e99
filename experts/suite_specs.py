"""Benchmark suite specifications: what each split of a named, versioned suite holds.

A suite is a JSON file ``experts/suite_data/<name>.json`` (shipped as package data), format
``asp_gym.suite`` version 1::

    {"format": "asp_gym.suite", "format_version": 1, "name": "flat-v0",
     "description": "...", "asp_gym_version": "0.1.0", "notes": "...",
     "splits": {"train": {"num_assemblies": 8000, "description": "...",
                          "config": {"seed": 7000000, "min_parts": 3, "max_parts": 7, ...},
                          "sha256": "<content hash>", "first_shard_sha256": "<content hash>"}, ...}}

``config`` holds the :class:`~experts.generation_config.GenerationConfig` fields that fix the data
(``workers``, ``backend`` and ``address`` only decide how it is made, so they are not allowed);
``seed``, ``min_parts``, ``max_parts``, ``infeasible_fraction``, ``robot`` and ``shard_size`` must be
given, so a change of a default cannot change a suite. ``sha256`` is the content hash of the whole split
and ``first_shard_sha256`` that of its first shard (:mod:`experts.suite_hash`); null in a spec that is
not fixed yet (see ``asp-gym suite --print-hash``). ``asp_gym_version`` is the version that fixed them;
``notes`` (optional) goes into the card verbatim (e.g. measured generation times).

Reserved seeds
==============

Development (tests, benchmarks, the README's datasets) uses small seeds: every literal seed in the
repository is below 20,000. Suites draw theirs from :data:`RESERVED_SEEDS`, 7,000,000 .. 7,000,999
(``flat-v0`` uses 7,000,000 + k for its k-th split; a later suite takes the next block of 100), so no
split shares a seed with development data or with another split. A shard ``i`` of seed ``s`` is drawn
from ``SeedSequence([s, i])`` (:mod:`experts.generate`), so different seeds give independent streams;
the tests also check the splits are disjoint by assembly content hash.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from experts.generation_config import GenerationConfig

__all__ = ["SPEC_DIR", "SUITE_FORMAT", "SUITE_FORMAT_VERSION", "RESERVED_SEEDS", "SuiteSplit", "Suite",
           "suite_names", "get_suite"]

SPEC_DIR = Path(__file__).resolve().parent / "suite_data"
"""Directory of the shipped suite specifications (``<name>.json``) and cards (``<name>.md``)."""

SUITE_FORMAT = "asp_gym.suite"
SUITE_FORMAT_VERSION = 1

RESERVED_SEEDS = range(7_000_000, 7_001_000)
"""Dataset seeds reserved for suites (see the module docstring); development never uses them."""

_REQUIRED = ("seed", "min_parts", "max_parts", "infeasible_fraction", "robot", "shard_size")
_HOW_NOT_WHAT = ("workers", "backend", "address")
_NAME = re.compile(r"[a-z0-9][a-z0-9_]*(-[a-z0-9_]+)*-v\d+")
_SPLIT = re.compile(r"[a-z][a-z0-9-]*")
_SHA = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class SuiteSplit:
    """One split of a suite.

    :param name: the split's name (e.g. ``test-large``).
    :param num_assemblies: its number of assemblies.
    :param config: what it holds (``workers`` None; :func:`experts.load_suite` sets it).
    :param description: one sentence on what the split is for.
    :param sha256: committed content hash of the split (None: not fixed yet).
    :param first_shard_sha256: committed content hash of its first shard (None: not fixed yet).
    """

    name: str
    num_assemblies: int
    config: GenerationConfig
    description: str = ""
    sha256: str | None = None
    first_shard_sha256: str | None = None

    @property
    def first_shard_size(self) -> int:
        """Records in the first shard."""
        return min(self.config.shard_size, self.num_assemblies)


@dataclass(frozen=True)
class Suite:
    """A named, versioned benchmark suite (see the module docstring).

    :param name: e.g. ``flat-v0``.
    :param splits: the splits by name, in spec order (read-only).
    :param description: what the suite is.
    :param asp_gym_version: the asp_gym version that fixed the hashes.
    :param notes: free text for the card (e.g. measured generation times).
    :param path: the specification file.
    """

    name: str
    splits: Mapping[str, SuiteSplit]
    description: str = ""
    asp_gym_version: str = ""
    notes: str = ""
    path: Path | None = None

    def split(self, name: str) -> SuiteSplit:
        """The split ``name``; ValueError listing the splits for an unknown one."""
        try:
            return self.splits[name]
        except (KeyError, TypeError):
            raise ValueError(f"suite {self.name}: unknown split {name!r}; splits: {', '.join(self.splits)}") from None


def suite_names() -> list[str]:
    """The names of the shipped suites."""
    return sorted(p.stem for p in SPEC_DIR.glob("*.json"))


def get_suite(suite: str | os.PathLike | Suite) -> Suite:
    """The suite named ``suite`` (a shipped one), or read from a spec file path (``*.json``); a
    :class:`Suite` is returned unchanged.

    :raises ValueError: for an unknown name (listing the shipped ones) or an invalid spec (naming the file
        and the field).
    """
    if isinstance(suite, Suite):
        return suite
    text = os.fspath(suite)
    if text.endswith(".json"):
        path = Path(text).expanduser()
    else:
        path = SPEC_DIR / f"{text}.json"
        if not _NAME.fullmatch(text) or not path.is_file():
            raise ValueError(f"unknown suite {text!r}; shipped suites: {', '.join(suite_names())} (or pass "
                             "the path of a suite spec *.json)")
    from asp_gym.files import read_text_file

    try:
        raw = json.loads(read_text_file(path, "a suite spec (JSON)", 1 << 20))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    return _parse(raw, path)


def _parse(raw: Any, path: Path) -> Suite:
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: a suite spec must be a JSON object")
    if raw.get("format") != SUITE_FORMAT or raw.get("format_version") != SUITE_FORMAT_VERSION:
        raise ValueError(f"{path}: not a suite spec of format {SUITE_FORMAT!r} version {SUITE_FORMAT_VERSION}")
    name = raw.get("name")
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"{path}: name={name!r}: must look like 'flat-v0' (lower case, ending in -v<N>)")
    splits = raw.get("splits")
    if not isinstance(splits, dict) or not splits:
        raise ValueError(f"{path}: 'splits' must be a non-empty object of split name -> split")
    parsed = {k: _parse_split(k, v, f"{path}: split {k!r}") for k, v in splits.items()}
    seeds = [s.config.seed for s in parsed.values()]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{path}: two splits share a seed ({seeds}); give every split its own reserved seed")
    return Suite(name, MappingProxyType(parsed), str(raw.get("description", "")), str(raw.get("asp_gym_version", "")),
                 str(raw.get("notes", "")), path)


def _parse_split(name: str, raw: Any, where: str) -> SuiteSplit:
    if not _SPLIT.fullmatch(name):
        raise ValueError(f"{where}: a split name is lower case letters, digits and '-'")
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be an object")
    num = raw.get("num_assemblies")
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ValueError(f"{where}: num_assemblies={num!r}: must be an integer >= 1")
    cfg = raw.get("config")
    if not isinstance(cfg, dict):
        raise ValueError(f"{where}: 'config' must be an object of GenerationConfig fields")
    known = {f.name for f in dataclasses.fields(GenerationConfig)} - set(_HOW_NOT_WHAT)
    bad = sorted(set(cfg) - known)
    missing = [k for k in _REQUIRED if k not in cfg]
    if bad or missing:
        raise ValueError(f"{where}: config: " + "; ".join(
            ([f"unknown or not allowed: {', '.join(bad)}"] if bad else [])
            + ([f"missing: {', '.join(missing)}"] if missing else [])))
    seed = cfg["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed not in RESERVED_SEEDS:
        raise ValueError(f"{where}: config.seed={seed!r}: must be a reserved suite seed in "
                         f"[{RESERVED_SEEDS.start}, {RESERVED_SEEDS.stop}) (see experts.suite_specs)")
    try:
        config = GenerationConfig(**{**cfg, "size_weights": _tuple(cfg.get("size_weights"))})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    hashes = {k: raw.get(k) for k in ("sha256", "first_shard_sha256")}
    for k, v in hashes.items():
        if v is not None and not (isinstance(v, str) and _SHA.fullmatch(v)):
            raise ValueError(f"{where}: {k}={v!r}: must be 64 lower-case hex digits or null")
    return SuiteSplit(name, num, config, str(raw.get("description", "")), **hashes)


def _tuple(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v
