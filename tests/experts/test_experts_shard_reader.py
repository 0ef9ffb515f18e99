"""Reading shard files (experts/shard_reader.py): the stored form, checksums, corrupt and hostile contents."""

from __future__ import annotations

import gzip
import json

import pytest
from dataset_files import copy_dataset, rewrite_shard

from experts import DatasetError, load_dataset
from experts.manifest import read_manifest
from experts.shard_reader import read_shard, shard_is_intact


def test_shards_are_reproducible_gzip_jsonl(reference):
    raw = gzip.decompress((reference / "shard-00000.jsonl.gz").read_bytes()).decode()
    lines = raw.splitlines()
    assert len(lines) == 8
    rec = json.loads(lines[0])
    assert set(rec) == {"index", "num_parts", "feasible", "num_sequences", "assembly", "table"}
    assert isinstance(rec["num_sequences"], str) and rec["assembly"]["schema"] == "asp_gym.assembly"


def test_missing_and_modified_shards(reference, tmp_path):
    path = copy_dataset(reference, tmp_path, "a")
    (path / "shard-00001.jsonl.gz").unlink()
    with pytest.raises(DatasetError, match=r"shard-00001.jsonl.gz: listed in manifest.json but missing"):
        load_dataset(path)
    path = copy_dataset(reference, tmp_path, "b")
    (path / "shard-00002.jsonl.gz").write_bytes(b"garbage")
    with pytest.raises(DatasetError, match=r"shard-00002.jsonl.gz: sha256 does not match"):
        load_dataset(path)
    with pytest.raises(DatasetError, match=r"shard-00002.jsonl.gz: not a readable gzip"):
        load_dataset(path, verify=False)


def test_hostile_shard_contents_are_dataset_errors(reference, tmp_path):
    path = copy_dataset(reference, tmp_path, "s")
    f = path / "shard-00000.jsonl.gz"
    f.write_bytes(gzip.compress(b"\n" * (10 << 20), compresslevel=1))  # 10 MB of nothing for 8 records
    with pytest.raises(DatasetError, match="decompresses to more than"):
        load_dataset(path, verify=False)
    path = copy_dataset(reference, tmp_path, "d")
    rewrite_shard(path, lambda ls: ["[" * 50_000 + "]" * 50_000] + ls[1:])
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz: line 1: invalid JSON: nested too deeply"):
        load_dataset(path, verify=False)

    def huge_table(ls):
        rec = json.loads(ls[0])
        rec["table"]["variants"] = 10 ** 9  # would allocate a billion bits per part
        return [json.dumps(rec)] + ls[1:]

    path = copy_dataset(reference, tmp_path, "t")
    rewrite_shard(path, huge_table)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:1: field 'table': field 'table.variants'"):
        _ = load_dataset(path, verify=False)[0].table


def test_read_shard_and_shard_is_intact(reference, tmp_path):
    entry = read_manifest(reference)["shards"][1]
    records = read_shard(reference, entry, verify=True)
    assert [r.index for r in records] == list(range(8, 16))
    assert records[0].source == f"{reference / 'shard-00001.jsonl.gz'}:1"
    assert shard_is_intact(reference, entry)
    path = copy_dataset(reference, tmp_path)
    (path / entry["file"]).write_bytes(b"x")
    assert not shard_is_intact(path, entry)
    (path / entry["file"]).unlink()
    assert not shard_is_intact(path, entry)
