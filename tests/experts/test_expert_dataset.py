"""The dataset format and its reading (experts/dataset.py): round trip, codec, splits, corrupt-file
errors, the robot of a dataset and the dataset card. Generation itself: test_expert_generate.py."""

from __future__ import annotations

import dataclasses
import gzip
import json
import shutil

import numpy as np
import pytest

from asp_gym.assembly import Assembly
from asp_gym.sim.checker import PlacementChecker
from asp_gym.sim.robot import get_robot
from experts import Dataset, DatasetError, GenerationConfig, generate_dataset, load_dataset
from experts.cli import main as cli_main
from experts.table_codec import table_from_json, table_to_json


def test_round_trip_and_quotas(reference):
    ds = load_dataset(reference)
    m = ds.manifest
    assert m["format"] == "asp_gym.expert_dataset" and m["format_version"] == 1
    assert m["params"]["robot"] == "iiwa7" and m["params"]["seed"] == 7
    assert m["requested"] == {"num_assemblies": 28, "num_feasible": 21, "num_infeasible": 7}
    assert len(ds) == 28 and [r.index for r in ds] == list(range(28))
    assert sum(r.feasible for r in ds) == 21
    assert [s["num_infeasible"] for s in m["shards"]] == [2, 2, 2, 1]
    assert {r.num_parts for r in ds} <= set(range(3, 7))
    checker = PlacementChecker()
    for r in ds:
        sol = r.solution  # recomputed from the stored table, checked against the stored labels
        assert sol.feasible == r.feasible and sol.num_sequences == r.num_sequences
        assert r.assembly.num_parts == r.num_parts
    for r in list(ds)[:5]:  # the stored table is what the simulator computes for the stored assembly
        assert r.table == checker.table(r.assembly)


def test_table_codec_round_trip(reference):
    r = load_dataset(reference)[0]
    assert table_from_json(table_to_json(r.table)) == r.table
    assert json.loads(json.dumps(table_to_json(r.table))) == r.to_json()["table"]


def test_shards_are_reproducible_gzip_jsonl(reference):
    raw = gzip.decompress((reference / "shard-00000.jsonl.gz").read_bytes()).decode()
    lines = raw.splitlines()
    assert len(lines) == 8
    rec = json.loads(lines[0])
    assert set(rec) == {"index", "num_parts", "feasible", "num_sequences", "assembly", "table"}
    assert isinstance(rec["num_sequences"], str) and rec["assembly"]["schema"] == "asp_gym.assembly"


# ---------------------------------------------------------------------------- splits
def test_filters_and_by_size(reference):
    ds = load_dataset(reference)
    assert all(r.feasible for r in ds.feasible_only()) and len(ds.feasible_only()) == 21
    assert len(ds.infeasible_only()) == 7
    groups = ds.by_size()
    assert sum(len(g) for g in groups.values()) == 28 and list(groups) == sorted(groups)
    assert all(r.num_parts == n for n, g in groups.items() for r in g)
    assert isinstance(ds[2:5], Dataset) and len(ds[2:5]) == 3 and ds[3].index == 3


def test_split_is_seeded_disjoint_and_stratified(reference):
    ds = load_dataset(reference)
    train, val, test = ds.split((0.5, 0.25, 0.25), seed=1)
    ids = [{r.index for r in part} for part in (train, val, test)]
    assert not (ids[0] & ids[1] or ids[0] & ids[2] or ids[1] & ids[2])
    assert set.union(*ids) == set(range(28))
    again = ds.split((0.5, 0.25, 0.25), seed=1)
    assert [[r.index for r in p] for p in again] == [[r.index for r in p] for p in (train, val, test)]
    other = ds.split((0.5, 0.25, 0.25), seed=2)
    assert [r.index for r in other[0]] != [r.index for r in train]
    # per stratum (size, feasible) the train share is within rounding of 1/2
    for key in {(r.num_parts, r.feasible) for r in ds}:
        n_all = sum((r.num_parts, r.feasible) == key for r in ds)
        n_tr = sum((r.num_parts, r.feasible) == key for r in train)
        assert abs(n_tr - n_all / 2) <= 0.5 + 1e-9
    with pytest.raises(ValueError, match="sum to 1"):
        ds.split((0.5, 0.2))


def test_split_by_size_and_kfold(reference):
    ds = load_dataset(reference)
    train, test = ds.split_by_size([6])
    assert {r.num_parts for r in test} == {6} and 6 not in {r.num_parts for r in train}
    assert len(train) + len(test) == len(ds)
    tr2, _ = ds.split_by_size([6], train_sizes=[3])
    assert {r.num_parts for r in tr2} <= {3}
    folds = ds.kfold(4, seed=0)
    tests = [{r.index for r in te} for _, te in folds]
    assert sorted(i for t in tests for i in t) == list(range(28))
    for (tr, _), t in zip(folds, tests, strict=True):
        assert {r.index for r in tr} == set(range(28)) - t
    assert max(map(len, tests)) - min(map(len, tests)) <= 3
    assert [[r.index for r in te] for _, te in ds.kfold(4, seed=0)] == [sorted(t) for t in tests]
    with pytest.raises(ValueError):
        ds.kfold(1)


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


# ---------------------------------------------------------------------------- corrupt files
def _copy(reference, tmp_path, name="c"):
    path = tmp_path / name
    shutil.copytree(reference, path)
    return path


def test_missing_dataset_and_manifest(tmp_path):
    with pytest.raises(DatasetError, match="not a dataset directory"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"manifest.json: not found"):
        load_dataset(tmp_path / "empty")


def test_corrupt_manifest_names_the_line(reference, tmp_path):
    path = _copy(reference, tmp_path)
    text = (path / "manifest.json").read_text().splitlines()
    text[3] = text[3] + " oops"
    (path / "manifest.json").write_text("\n".join(text))
    with pytest.raises(DatasetError, match=r"manifest.json: line 4: invalid JSON"):
        load_dataset(path)


def test_unknown_format_version(reference, tmp_path):
    path = _copy(reference, tmp_path)
    m = json.loads((path / "manifest.json").read_text())
    m["format_version"] = 99
    (path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="unsupported version 99"):
        load_dataset(path)


def test_missing_and_modified_shards(reference, tmp_path):
    path = _copy(reference, tmp_path, "a")
    (path / "shard-00001.jsonl.gz").unlink()
    with pytest.raises(DatasetError, match=r"shard-00001.jsonl.gz: listed in manifest.json but missing"):
        load_dataset(path)
    path = _copy(reference, tmp_path, "b")
    (path / "shard-00002.jsonl.gz").write_bytes(b"garbage")
    with pytest.raises(DatasetError, match=r"shard-00002.jsonl.gz: sha256 does not match"):
        load_dataset(path)
    with pytest.raises(DatasetError, match=r"shard-00002.jsonl.gz: not a readable gzip"):
        load_dataset(path, verify=False)


def _rewrite_shard(path, fn):
    f = path / "shard-00000.jsonl.gz"
    lines = gzip.decompress(f.read_bytes()).decode().splitlines()
    f.write_bytes(gzip.compress(("\n".join(fn(lines)) + "\n").encode()))


def test_bad_record_lines_name_file_and_line(reference, tmp_path):
    path = _copy(reference, tmp_path, "a")
    _rewrite_shard(path, lambda ls: ls[:2] + ["{not json"] + ls[3:])
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz: line 3: invalid JSON"):
        load_dataset(path, verify=False)
    path = _copy(reference, tmp_path, "b")

    def drop_field(ls):
        rec = json.loads(ls[1])
        del rec["feasible"]
        return [ls[0], json.dumps(rec)] + ls[2:]

    _rewrite_shard(path, drop_field)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:2: field 'feasible'"):
        load_dataset(path, verify=False)
    path = _copy(reference, tmp_path, "c")

    def wrong_label(ls):
        rec = json.loads(ls[0])
        rec["num_sequences"] = str(int(rec["num_sequences"]) + 1)
        return [json.dumps(rec)] + ls[1:]

    _rewrite_shard(path, wrong_label)
    ds = load_dataset(path, verify=False)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:1: stored labels"):
        _ = ds[0].solution


# ---------------------------------------------------------------------------- the robot of a dataset
def test_robot_of_a_default_dataset(reference):
    ds = load_dataset(reference)
    assert ds.robot == get_robot("iiwa7")
    assert ds.robot.base_pos_m == (0.0, 0.0, 0.0) and ds.robot.base_yaw_deg == 0.0
    train, _ = ds.split((0.5, 0.5))
    (fold_train, fold_test), *_ = ds.kfold(2)
    for sub in (ds[:3], ds.feasible_only(), train, fold_train, fold_test, ds.by_size()[3]):
        assert sub.robot == ds.robot
    assert Dataset(list(ds)).robot is None  # built in memory: no manifest, no robot


@pytest.fixture(scope="module")
def offset_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("ds") / "offset"
    generate_dataset(path, 20, GenerationConfig(robot="iiwa7_offset", shard_size=10, workers=1), progress=False)
    return load_dataset(path)


def test_robot_of_an_offset_dataset(offset_dataset):
    robot = offset_dataset.robot
    assert robot == get_robot("iiwa7_offset") and robot.name == "iiwa7_offset"
    assert robot.base_pos_m == (-0.15, 0.30, 0.0) and robot.base_yaw_deg == 0.0
    assert offset_dataset.manifest["params"]["robot_spec"]["base_pos_m"] == [-0.15, 0.3, 0.0]
    assert offset_dataset.split((0.5, 0.5), seed=1)[1].robot == robot
    # the stored tables are what that robot computes
    checker = PlacementChecker(robot)
    for r in list(offset_dataset)[:3]:
        assert r.table == checker.table(r.assembly)


def _with_manifest(reference, tmp_path, edit):
    path = tmp_path / "edited"
    shutil.copytree(reference, path)
    m = json.loads((path / "manifest.json").read_text())
    edit(m["params"])
    (path / "manifest.json").write_text(json.dumps(m))
    return load_dataset(path)


def test_robot_with_a_recorded_base_pose_other_than_the_registered_one(reference, tmp_path):
    def move(p):
        p["robot_spec"]["base_pos_m"] = [0.1, -0.2, 0.0]
        p["robot_spec"]["base_yaw_deg"] = 15.0

    robot = _with_manifest(reference, tmp_path, move).robot
    assert robot == dataclasses.replace(get_robot("iiwa7"), base_pos_m=(0.1, -0.2, 0.0), base_yaw_deg=15.0)


def test_robot_unknown_to_this_code(reference, tmp_path):
    ds = _with_manifest(reference, tmp_path, lambda p: p.update(robot="ur5"))
    with pytest.raises(DatasetError, match=r"manifest.json: field 'params.robot': unknown robot 'ur5'"):
        _ = ds.robot


# ---------------------------------------------------------------------------- dataset card
def test_dataset_stats_card(tmp_path):
    path = tmp_path / "cli"
    generate_dataset(path, 12, GenerationConfig(infeasible_fraction=0.25, max_parts=6, seed=3, workers=1,
                                                shard_size=6), progress=False)
    assert cli_main(["dataset-stats", str(path)]) == 0
    card = (path / "card" / "card.md").read_text()
    for heading in ("## Counts", "## By size", "## Part-type mix", "## Surface distances", "![fig5_2.png]"):
        assert heading in card
    for png in ("parts_per_assembly", "part_type_mix", "orders_by_size", "max_distance_by_size",
                "min_distance_vs_feasibility", "fig5_2"):
        assert (path / "card" / f"{png}.png").stat().st_size > 1000
    stats = json.loads((path / "card" / "stats.json").read_text())
    assert stats["num_records"] == 12 and stats["num_feasible"] == 9
    assert stats["feasible_share"] == pytest.approx(0.75)
    out = tmp_path / "elsewhere"
    assert cli_main(["dataset-stats", str(path), "--out", str(out)]) == 0
    assert (out / "card.md").exists()


def test_dataset_stats_writes_no_card_into_the_dataset_but_its_own_folder(reference, tmp_path, capsys):
    import shutil

    from asp_gym.errors import EXIT_OUTPUT

    data = shutil.copytree(reference, tmp_path / "d")
    names = sorted(p.name for p in data.iterdir())
    for out in (data, data / "figures", data / "card" / ".." / "x"):
        assert cli_main(["dataset-stats", str(data), "--out", str(out)]) == EXIT_OUTPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"inside the input directory {data}" in err
    assert sorted(p.name for p in data.iterdir()) == names and len(load_dataset(data)) == 28
    assert cli_main(["dataset-stats", str(data), "--out", str(data / "card")]) == 0  # its documented default
    assert (data / "card" / "card.md").is_file() and len(load_dataset(data)) == 28


def test_surface_distance_stats_known_values():
    from asp_gym.assembly import Assembly, Part
    from asp_gym.parts import PartType
    from experts.stats import surface_distance_stats

    # two long profiles side by side (touching along their long faces), 180 x 20 mm each
    a = Assembly((Part(PartType.LONG_PROFILE, 500.0, 0.0), Part(PartType.LONG_PROFILE, 500.0, 20.0)))
    mx, mn = surface_distance_stats(a)
    assert mx == pytest.approx(18.0)  # left end of one to right end of the other
    assert mn == pytest.approx(2.0)  # long faces 2 cm apart (the touching pair, 0 cm, is excluded)
    single = Assembly((Part(PartType.SHORT_PROFILE, 500.0, 0.0),))
    assert all(np.isnan(surface_distance_stats(single)))


# ---------------------------------------------------------------------------- issue 10: hostile datasets
def _edit_manifest(path, fn):
    m = json.loads((path / "manifest.json").read_text())
    fn(m)
    (path / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize(("edit", "match"), [
    (lambda m: m["shards"][0].update(file="../../etc/passwd"), r"shards\[0\].file': '../../etc/passwd' is not a shard"),
    (lambda m: m["shards"][0].update(file="/etc/passwd"), r"shards\[0\].file'"),
    (lambda m: m["shards"][1].update(index=0), r"shards\[1\].index': 0 is not a distinct shard index"),
    (lambda m: m["shards"][0].update(num_records="8"), r"shards\[0\].num_records'"),
    (lambda m: m["shards"][0].update(sha256=None), r"shards\[0\].sha256'"),
    (lambda m: m.update(num_shards=-1), r"'num_shards'"),
])
def test_manifest_entries_are_checked_before_any_file_is_opened(reference, tmp_path, edit, match):
    path = _copy(reference, tmp_path, "m")
    _edit_manifest(path, edit)
    with pytest.raises(DatasetError, match=match):
        load_dataset(path)


@pytest.mark.parametrize(("text", "match"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"format": ' + "7" * 5000 + "}", "Exceeds the limit"),
    ('{"format": NaN', "line 1: invalid JSON"),
])
def test_hostile_manifest_text_is_one_dataset_error(reference, tmp_path, text, match):
    path = _copy(reference, tmp_path, "h")
    (path / "manifest.json").write_text(text)
    with pytest.raises(DatasetError, match=match) as exc:
        load_dataset(path)
    assert "\n" not in str(exc.value)


def test_hostile_shard_contents_are_dataset_errors(reference, tmp_path):
    path = _copy(reference, tmp_path, "s")
    f = path / "shard-00000.jsonl.gz"
    f.write_bytes(gzip.compress(b"\n" * (10 << 20), compresslevel=1))  # 10 MB of nothing for 8 records
    with pytest.raises(DatasetError, match="decompresses to more than"):
        load_dataset(path, verify=False)
    path = _copy(reference, tmp_path, "d")
    _rewrite_shard(path, lambda ls: ["[" * 50_000 + "]" * 50_000] + ls[1:])
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz: line 1: invalid JSON: nested too deeply"):
        load_dataset(path, verify=False)

    def huge_table(ls):
        rec = json.loads(ls[0])
        rec["table"]["variants"] = 10 ** 9  # would allocate a billion bits per part
        return [json.dumps(rec)] + ls[1:]

    path = _copy(reference, tmp_path, "t")
    _rewrite_shard(path, huge_table)
    with pytest.raises(DatasetError, match=r"shard-00000.jsonl.gz:1: field 'table': field 'table.variants'"):
        _ = load_dataset(path, verify=False)[0].table


def test_dataset_stats_checks_its_paths_first(reference, tmp_path, capsys):
    from asp_gym.errors import EXIT_OUTPUT
    from experts.errors import EXIT_DATASET

    (tmp_path / "blocker").write_text("x")
    assert cli_main(["dataset-stats", str(reference), "--out", str(tmp_path / "blocker")]) == EXIT_OUTPUT
    assert "blocker: is a file" in capsys.readouterr().err
    assert cli_main(["dataset-stats", str(tmp_path / "blocker")]) == EXIT_DATASET
    assert "not a dataset directory" in capsys.readouterr().err
