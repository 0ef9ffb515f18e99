"""The manifest of a dataset directory (experts/manifest.py): its checks, hostile texts, the enclosing dataset."""

from __future__ import annotations

import json

import pytest
from dataset_files import copy_dataset, edit_manifest

from experts import DatasetError, load_dataset
from experts.manifest import enclosing_dataset, read_manifest


def test_missing_dataset_and_manifest(tmp_path):
    with pytest.raises(DatasetError, match="not a dataset directory"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"manifest.json: not found"):
        load_dataset(tmp_path / "empty")


def test_corrupt_manifest_names_the_line(reference, tmp_path):
    path = copy_dataset(reference, tmp_path)
    text = (path / "manifest.json").read_text().splitlines()
    text[3] = text[3] + " oops"
    (path / "manifest.json").write_text("\n".join(text))
    with pytest.raises(DatasetError, match=r"manifest.json: line 4: invalid JSON"):
        load_dataset(path)


def test_unknown_format_version(reference, tmp_path):
    path = copy_dataset(reference, tmp_path)
    m = json.loads((path / "manifest.json").read_text())
    m["format_version"] = 99
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="unsupported version 99"):
        load_dataset(path)


@pytest.mark.parametrize(("edit", "match"), [
    (lambda m: m["shards"][0].update(file="../../etc/passwd"), r"shards\[0\].file': '../../etc/passwd' is not a shard"),
    (lambda m: m["shards"][0].update(file="/etc/passwd"), r"shards\[0\].file'"),
    (lambda m: m["shards"][1].update(index=0), r"shards\[1\].index': 0 is not a distinct shard index"),
    (lambda m: m["shards"][0].update(num_records="8"), r"shards\[0\].num_records'"),
    (lambda m: m["shards"][0].update(sha256=None), r"shards\[0\].sha256'"),
    (lambda m: m.update(num_shards=-1), r"'num_shards'"),
])
def test_manifest_entries_are_checked_before_any_file_is_opened(reference, tmp_path, edit, match):
    path = copy_dataset(reference, tmp_path, "m")
    edit_manifest(path, edit)
    with pytest.raises(DatasetError, match=match):
        load_dataset(path)


@pytest.mark.parametrize(("text", "match"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"format": ' + "7" * 5000 + "}", "Exceeds the limit"),
    ('{"format": NaN', "line 1: invalid JSON"),
])
def test_hostile_manifest_text_is_one_dataset_error(reference, tmp_path, text, match):
    path = copy_dataset(reference, tmp_path, "h")
    (path / "manifest.json").write_text(text)
    with pytest.raises(DatasetError, match=match) as exc:
        load_dataset(path)
    assert "\n" not in str(exc.value)


def test_read_manifest_returns_the_checked_manifest(reference):
    m = read_manifest(reference)
    assert m == json.loads((reference / "manifest.json").read_text())
    assert m["complete"] and m["num_shards"] == len(m["shards"]) == 4


def test_enclosing_dataset_finds_the_directory_a_path_lies_in(reference, tmp_path):
    assert enclosing_dataset(reference) == reference.resolve()
    assert enclosing_dataset(reference / "card" / "x" / "card.md") == reference.resolve()
    assert enclosing_dataset(tmp_path / "elsewhere") is None
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "manifest.json").write_text('{"format": "something else"}')
    assert enclosing_dataset(tmp_path / "other" / "f") is None
