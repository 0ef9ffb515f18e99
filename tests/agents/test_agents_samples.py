"""Imitation samples (assembly, state, multi-hot expert target) and their dense batches."""

import numpy as np
import pytest
import torch

from agents.graph_data import AssemblyTensors
from agents.samples import StateDataset, build_samples


def test_build_samples(toy_records):
    feas = [r for r in toy_records if r.feasible]
    ds = build_samples(toy_records)
    assert isinstance(ds, StateDataset) and ds.num_assemblies == len(feas)
    assert len(ds) == sum(len(r.solution.expert_states()) for r in feas)
    for k in range(len(ds)):
        rec = feas[int(ds.graph_index[k])]
        assert int(ds.targets[k]) == rec.solution.expert_action_mask(int(ds.states[k]))
    assert ds.records.tolist() == [i for i, r in enumerate(toy_records) if r.feasible]
    np.testing.assert_array_equal(ds.num_parts, [r.num_parts for r in feas])
    binary = build_samples(toy_records, binary=True)
    assert binary.num_assemblies == len(toy_records) and len(binary) == len(ds) + 1
    last = binary.graph_index == binary.num_assemblies - 1
    assert binary.states[last].tolist() == [0] and binary.targets[last].tolist() == [0]
    assert binary.feasible.tolist() == [r.feasible for r in toy_records]


def test_state_cap_keeps_the_initial_state_and_is_seeded(toy_records):
    ds = build_samples(toy_records)
    capped = build_samples(toy_records, max_states_per_assembly=2, seed=1)
    counts = np.bincount(capped.graph_index)
    full = np.bincount(ds.graph_index)
    np.testing.assert_array_equal(counts, np.minimum(full, 2))
    for g in range(capped.num_assemblies):
        st = capped.states[capped.graph_index == g].tolist()
        assert st[0] == 0 and set(st) <= set(ds.states[ds.graph_index == g].tolist())
    again = build_samples(toy_records, max_states_per_assembly=2, seed=1)
    np.testing.assert_array_equal(again.states, capped.states)


def test_batches_cover_every_sample_once_and_keep_assemblies_whole(toy_records):
    ds = build_samples(toy_records)
    seen: list[tuple[int, int]] = []
    sizes = np.bincount(ds.graph_index)
    for b in ds.batches(5, shuffle=True, rng=np.random.default_rng(0)):
        # a batch holds whole assemblies; it exceeds the size only when one assembly alone does
        per = torch.bincount(b.graph_index).tolist()
        assert b.num_states <= 5 or len(per) == 1
        for row in range(b.num_states):
            n = int(b.part_mask[row].sum())
            state = int(sum(int(f) << i for i, f in enumerate(b.flags[row, :n].tolist())))
            target = int(sum(int(t) << i for i, t in enumerate(b.target[row, :n].tolist())))
            seen.append((state, target))
    expected = sorted(zip(ds.states.tolist(), ds.targets.tolist(), strict=True))
    assert sorted(seen) == expected and sum(sizes) == len(seen)
    with pytest.raises(ValueError, match="rng"):
        next(ds.batches(5, shuffle=True))


def test_subset_reindexes(toy_records):
    ds = build_samples(toy_records)
    sub = ds.subset([2, 0])
    assert sub.num_assemblies == 2
    assert sub.assemblies[0] is ds.assemblies[0] and sub.assemblies[1] is ds.assemblies[2]
    np.testing.assert_array_equal(sub.states, np.concatenate([ds.states[ds.graph_index == 0],
                                                              ds.states[ds.graph_index == 2]]))
    assert set(sub.graph_index.tolist()) == {0, 1}


def test_samples_use_the_datasets_robot(offset_dataset):
    recs = offset_dataset[:4]
    ds = build_samples(recs)
    assert ds.robot.name == "iiwa7_offset"  # from Dataset.robot
    first = next(r for r in recs if r.feasible)
    torch.testing.assert_close(ds.assemblies[0].workspace_m,
                               AssemblyTensors.from_assembly(first.assembly, "iiwa7_offset").workspace_m)
    default = build_samples(list(recs))  # a plain list has no robot: the default robot's frame
    assert default.robot is None
    assert not torch.allclose(default.assemblies[0].workspace_m, ds.assemblies[0].workspace_m)
