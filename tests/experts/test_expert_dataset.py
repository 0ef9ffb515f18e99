"""A loaded dataset (experts/dataset.py): round trip, filters, seeded splits, k-fold, the robot of a dataset.
The format's parts: test_experts_manifest.py, test_experts_shard_reader.py, test_experts_records.py,
test_experts_table_codec.py; generation: test_expert_generate.py."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from asp_gym.sim.checker import PlacementChecker
from asp_gym.sim.robot import get_robot
from experts import Dataset, DatasetError, GenerationConfig, generate_dataset, load_dataset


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
