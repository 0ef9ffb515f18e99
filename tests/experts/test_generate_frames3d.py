"""generate_dataset on the frames3d level: sharded, resumable (byte-identical to one uninterrupted run), the level
and the hold budget in the manifest, records that load and verify; the flat manifest gains nothing."""

from __future__ import annotations

import json

import pytest

import experts
from experts import GenerationConfig, generate_dataset, load_dataset
from experts.generation_plan import plan_generation

FRAMES = GenerationConfig(level="frames3d", hold_budget=1, infeasible_fraction=None, min_parts=3, max_parts=4,
                          seed=5, shard_size=2, workers=1)


def shard_bytes(path):
    return {p.name: p.read_bytes() for p in sorted(path.glob("shard-*.jsonl.gz"))}


@pytest.fixture(scope="module")
def frames_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("frames") / "ds"
    res = generate_dataset(path, 5, FRAMES, progress=False)
    assert res.complete and res.num_shards == 3 and res.num_records == 5
    return path


def test_manifest_records_the_level_and_budget(frames_dataset):
    m = json.loads((frames_dataset / "manifest.json").read_text())
    assert m["params"]["level"] == "frames3d" and m["params"]["hold_budget"] == 1
    assert set(m["params"]["generator"]) >= {"kind_weights", "reach_mm", "min_parts", "max_parts"}
    ds = load_dataset(frames_dataset)
    assert ds.level == "frames3d" and ds.hold_budget == 1 and len(ds) == 5
    for rec in ds:
        assert rec.assembly.level == "frames3d" and rec.table.level == "frames3d" and rec.table.hold_budget == 1
        assert rec.kind in {"portal", "side_beam", "cantilever", "span", "stack"}
        assert rec.solution.num_sequences == rec.num_sequences  # re-solved from the stored table
        assert rec.table == experts.solve(rec.assembly).table  # the stored facts are the checker's
        for order in rec.solution.sequences(limit=20):
            assert rec.table.is_valid_sequence(order)


def test_resumed_run_is_byte_identical(frames_dataset, tmp_path):
    path = tmp_path / "chunked"
    first = generate_dataset(path, 5, FRAMES, progress=False, max_new_shards=1)
    assert not first.complete and first.shards_done == 1
    rest = generate_dataset(path, 5, FRAMES, progress=False, resume=True)
    assert rest.complete and rest.shards_generated == 2
    assert shard_bytes(path) == shard_bytes(frames_dataset)
    with pytest.raises(experts.DatasetError, match="hold_budget: on disk 1, now 0"):
        generate_dataset(path, 5, FRAMES, progress=False, resume=True, hold_budget=0)


def test_flat_manifest_params_gain_nothing(tmp_path):
    flat = plan_generation(tmp_path / "flat", 4, GenerationConfig(workers=1), None, None, {}).params
    assert "level" not in flat and "hold_budget" not in flat
    frames = plan_generation(tmp_path / "f", 4, FRAMES, None, None, {}).params
    assert {k: v for k, v in frames.items() if k not in ("level", "hold_budget", "generator")} == {
        k: v for k, v in plan_generation(tmp_path / "g", 4, GenerationConfig(
            infeasible_fraction=None, min_parts=3, max_parts=4, seed=5, shard_size=2, workers=1), None, None,
            {}).params.items() if k != "generator"}


@pytest.mark.parametrize("changes, match", [
    ({"level": "3d"}, "level='3d'"),
    ({"hold_budget": 0}, "flat level holds nothing"),
    ({"level": "frames3d", "hold_budget": -1}, "hold_budget"),
    ({"level": "frames3d", "min_parts": 1}, "at least 2 parts"),
    ({"level": "frames3d", "generator_params": {"type_weights": (1, 1, 1)}}, "generator_params"),
])
def test_level_fields_are_checked(changes, match):
    with pytest.raises(ValueError, match=match):
        GenerationConfig(**changes)


def test_card_of_a_frames3d_dataset(frames_dataset, tmp_path):
    m = json.loads((frames_dataset / "manifest.json").read_text())
    drawn = {}
    for shard in m["shards"]:
        assert sum(f + i for f, i in shard["drawn_by_kind"].values()) == shard["draws"]
        for kind, (f, i) in shard["drawn_by_kind"].items():
            drawn[kind] = [drawn.get(kind, [0, 0])[0] + f, drawn.get(kind, [0, 0])[1] + i]
    ds = load_dataset(frames_dataset)
    st = experts.compute_stats(ds)
    assert st["level"] == "frames3d" and st["hold_budget"] == 1
    assert {k: [b["natural_feasible"], b["natural_infeasible"]] for k, b in st["by_kind"].items()} == drawn
    assert sum(b["feasible"] + b["infeasible"] for b in st["by_kind"].values()) == len(ds)
    assert set(st["part_types"]["feasible"]) == {"short profile", "long profile", "angle bracket", "post",
                                                  "medium profile"}
    assert all(v["max_distance_cm"]["n"] for v in st["by_size"].values())  # z planes count as parallel too
    card = experts.write_card(ds, tmp_path / "card").read_text()
    assert "## By construction kind (level `frames3d`, hold budget 1)" in card
    assert "| class | short profile | long profile | angle bracket | post | medium profile |" in card


def test_flat_shard_entries_have_no_kinds(tmp_path):
    generate_dataset(tmp_path / "flat", 2, GenerationConfig(min_parts=3, max_parts=3, workers=1,
                                                             infeasible_fraction=None), progress=False)
    (shard,) = json.loads((tmp_path / "flat" / "manifest.json").read_text())["shards"]
    assert "drawn_by_kind" not in shard
    assert "by_kind" not in experts.compute_stats(load_dataset(tmp_path / "flat"), labels=False)


@pytest.mark.slow  # a Ray cluster takes seconds to start
def test_ray_writes_the_bytes_of_the_process_backend(ray_cluster, frames_dataset, tmp_path):
    path = tmp_path / "ray"
    res = generate_dataset(path, 5, FRAMES, backend="ray", workers=2, progress=False)
    assert res.complete and shard_bytes(path) == shard_bytes(frames_dataset)
    assert (path / "manifest.json").read_bytes() == (frames_dataset / "manifest.json").read_bytes()
