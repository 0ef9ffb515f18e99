"""Fuzzing dataset directories (issue 10): any corruption of the manifest, a shard file or a record either
loads or raises DatasetError -- never another exception -- and loading changes nothing on disk; resuming a
generation whose shards were damaged restores them byte for byte."""

from __future__ import annotations

import gzip
import hashlib
import json
import shutil
import tempfile
import warnings
from pathlib import Path

import pytest
from fuzz_strategies import fuzz_settings, json_values, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from experts import DatasetError, GenerationConfig, generate_dataset, load_dataset

CONFIG = GenerationConfig(infeasible_fraction=None, min_parts=2, max_parts=5, seed=11, shard_size=3, workers=1)
NUM = 6


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("fuzz-ds") / "ds"
    generate_dataset(path, NUM, CONFIG, progress=False)
    return path


def _files(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def _reseal(path: Path, name: str, data: bytes) -> None:
    """Write shard ``name`` and record its new sha256 in the manifest (so checks get past the checksum)."""
    (path / name).write_bytes(data)
    m = json.loads((path / "manifest.json").read_text())
    for s in m["shards"]:
        if s["file"] == name:
            s["sha256"] = hashlib.sha256(data).hexdigest()
    (path / "manifest.json").write_text(json.dumps(m))


def _json_paths(doc, prefix=()):
    out = [list(prefix)]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _json_paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _json_paths(v, (*prefix, i))
    return out


def _replace(doc, path, value):
    if not path:
        return value
    if isinstance(doc, dict):
        return {**doc, path[0]: _replace(doc[path[0]], path[1:], value)}
    return [*doc[: path[0]], _replace(doc[path[0]], path[1:], value), *doc[path[0] + 1:]]


@st.composite
def corruption(draw, original: Path):
    """``(file name, new bytes, reseal)``: one damaged file of the dataset."""
    files = _files(original)
    kind = draw(st.sampled_from(["manifest_bytes", "manifest_field", "shard_bytes", "record_field", "record_line"]))
    if kind == "manifest_bytes":
        return "manifest.json", draw(mutated_bytes(files["manifest.json"])), False
    if kind == "manifest_field":
        m = json.loads(files["manifest.json"])
        path = draw(st.sampled_from(_json_paths(m)))
        return "manifest.json", json.dumps(_replace(m, path, draw(json_values))).encode(), False
    shard = draw(st.sampled_from(sorted(n for n in files if n.startswith("shard-"))))
    if kind == "shard_bytes":
        return shard, draw(mutated_bytes(files[shard])), draw(st.booleans())
    lines = gzip.decompress(files[shard]).decode().splitlines()
    i = draw(st.integers(0, len(lines) - 1))
    if kind == "record_field":
        rec = json.loads(lines[i])
        path = draw(st.sampled_from(_json_paths(rec)))
        lines[i] = json.dumps(_replace(rec, path, draw(json_values)))
    else:
        lines[i] = draw(mutated_bytes(lines[i].encode())).decode("utf-8", "replace")
    return shard, gzip.compress(("\n".join(lines) + "\n").encode()), True


def _touch_every_label(ds) -> None:
    for r in ds:
        for attr in ("assembly", "table", "solution"):
            try:
                getattr(r, attr)
            except DatasetError as exc:
                assert "\n" not in str(exc)


@fuzz_settings(1.0)
@given(data=st.data())
def test_a_damaged_dataset_loads_or_raises_dataset_error(original, data):
    name, blob, reseal = data.draw(corruption(original))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ds"
        shutil.copytree(original, path)
        if reseal:
            _reseal(path, name, blob)
        else:
            (path / name).write_bytes(blob)
        before = _files(path)
        for kwargs in ({}, {"verify": False}, {"allow_incomplete": True, "verify": False}):
            try:
                ds = load_dataset(path, **kwargs)
            except DatasetError as exc:
                assert str(exc) and "\n" not in str(exc)
            else:
                _touch_every_label(ds)
                try:
                    _ = ds.robot
                except DatasetError as exc:
                    assert "\n" not in str(exc)
        assert _files(path) == before  # reading never writes


@fuzz_settings(0.1)
@given(data=st.data())
def test_resume_restores_damaged_shards_byte_for_byte(original, data):
    files = _files(original)
    shard = data.draw(st.sampled_from(sorted(n for n in files if n.startswith("shard-"))))
    damage = data.draw(st.sampled_from(["mutate", "delete"]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ds"
        shutil.copytree(original, path)
        if damage == "delete":
            (path / shard).unlink()
        else:
            (path / shard).write_bytes(data.draw(mutated_bytes(files[shard])))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            res = generate_dataset(path, NUM, CONFIG, resume=True, progress=False)
        assert res.complete and _files(path) == files
