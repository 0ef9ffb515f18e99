"""One record of a dataset (experts/records.py): lazy parsing, pickling, the checks of a stored line."""

from __future__ import annotations

import json

import pytest
from dataset_files import copy_dataset, rewrite_shard

from asp_gym.assembly import Assembly
from experts import DatasetError, load_dataset
from experts.records import Record, record_to_json


def test_records_pickle(reference):
    import pickle

    ds = load_dataset(reference)
    back = pickle.loads(pickle.dumps(ds))
    assert [r.num_sequences for r in back] == [r.num_sequences for r in ds]
    assert back[0].solution.num_sequences == ds[0].num_sequences


def test_loaded_records_keep_their_line_as_text_and_parse_it_once(reference):
    import gc

    ds = load_dataset(reference)
    r = ds[0]
    assert isinstance(r._text, str) and r._raw is None and not gc.is_tracked(r._text)
    obj = r.to_json()
    assert obj["index"] == r.index and obj["num_parts"] == r.num_parts
    a = r.assembly
    assert r._raw is not None  # parsed once, kept until the table is built too
    t = r.table
    assert r._raw is None and r.assembly is a and r.table is t  # then only the text again
    assert r.to_json() == obj and Assembly.from_dict(obj["assembly"]) == a


def test_bad_record_lines_name_file_and_line(reference, tmp_path):
    path = copy_dataset(reference, tmp_path, "a")
    rewrite_shard(path, lambda ls: ls[:2] + ["{not json"] + ls[3:])
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz: line 3: invalid JSON"):
        load_dataset(path, verify=False)
    path = copy_dataset(reference, tmp_path, "b")

    def drop_field(ls):
        rec = json.loads(ls[1])
        del rec["feasible"]
        return [ls[0], json.dumps(rec)] + ls[2:]

    rewrite_shard(path, drop_field)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:2: field 'feasible'"):
        load_dataset(path, verify=False)
    path = copy_dataset(reference, tmp_path, "c")

    def wrong_label(ls):
        rec = json.loads(ls[0])
        rec["num_sequences"] = str(int(rec["num_sequences"]) + 1)
        return [json.dumps(rec)] + ls[1:]

    rewrite_shard(path, wrong_label)
    ds = load_dataset(path, verify=False)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:1: stored labels"):
        _ = ds[0].solution


def test_record_to_json_is_what_a_loaded_record_stores(reference):
    r = load_dataset(reference)[5]
    assert record_to_json(r.index, r.assembly, r.table, r.solution) == r.to_json()
    again = Record(record_to_json(r.index, r.assembly, r.table, r.solution), "mem:1")
    assert (again.feasible, again.num_sequences, again.table) == (r.feasible, r.num_sequences, r.table)


@pytest.mark.parametrize(("change", "match"), [
    (lambda d: d.update(num_parts=0), r"mem:1: field 'num_parts': 0 is not in \[1, 24\]"),
    (lambda d: d.update(index="3"), r"mem:1: field 'index': expected an integer, got '3'"),
    (lambda d: d.update(num_sequences="-1"), r"mem:1: field 'num_sequences': expected a decimal string"),
    (lambda d: d.pop("assembly"), r"mem:1: field 'assembly': missing or not an object"),
])
def test_a_malformed_record_is_a_dataset_error_naming_where(reference, change, match):
    d = load_dataset(reference)[0].to_json()
    change(d)
    with pytest.raises(DatasetError, match=match):
        Record(d, "mem:1")
