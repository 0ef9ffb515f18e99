"""Fixtures for the agents tests (the toy assemblies themselves are in ``tests/_support/toys.py``).

Real data: ``tiny_dataset_dir`` (60 assemblies for the default robot) and ``offset_dataset_dir`` (30 for
``iiwa7_offset``; ``infeasible_dataset_dir`` holds 4 infeasible ones only) are generated once per session with
MuJoCo (about a second each); ``heldout_validity``
is a validity model fitted on 47 of the 60 assemblies, tested on the other 13.
"""

from __future__ import annotations

import numpy as np
import pytest
from toys import ToyRecord, make_record, synthetic_table, toy_assemblies

from asp_gym import ValidityTable

HELDOUT_VALIDITY_CONFIG = {"hidden": 64, "layers": 3, "epochs": 1, "min_steps": 1500, "batch_size": 256,
                           "lr": 4e-3}
"""A validity model small enough to fit in a few seconds that still generalises to held-out assemblies."""


@pytest.fixture(scope="session")
def toy_records() -> list[ToyRecord]:
    """Feasible toy records (seeds searched so each table is feasible) plus one infeasible record."""
    out = []
    for i, a in enumerate(toy_assemblies()):
        for seed in range(100):
            rec = make_record(a, synthetic_table(a, 1000 * i + seed))
            if rec.feasible and rec.num_sequences < a.num_parts ** 2:
                out.append(rec)
                break
    a = toy_assemblies()[1]
    n = a.num_parts
    blocked = np.full((n, 1), (1 << n) - 1, dtype=np.int64) & ~(np.int64(1) << np.arange(n, dtype=np.int64))[:, None]
    table = ValidityTable(np.ones((n, 1), bool), blocked, np.array([6, 1, 1], np.int64), np.ones(n, bool))
    out.append(make_record(a, table))
    assert out[-1].feasible is False and sum(r.feasible for r in out) == len(toy_assemblies())
    return out


@pytest.fixture(scope="session")
def tiny_dataset_dir(tmp_path_factory):
    """A real 60-assembly expert dataset on disk (MuJoCo checks; a few seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "tiny"
    experts.generate_dataset(path, 60, workers=1, progress=False, seed=3, shard_size=30)
    return path


@pytest.fixture(scope="session")
def tiny_dataset(tiny_dataset_dir):
    import experts

    return experts.load_dataset(tiny_dataset_dir)


@pytest.fixture(scope="session")
def offset_dataset_dir(tmp_path_factory):
    """A real 30-assembly dataset labelled with the ``iiwa7_offset`` robot (base at (-0.15, 0.30) m)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "offset"
    experts.generate_dataset(path, 30, workers=1, progress=False, robot="iiwa7_offset", shard_size=15)
    return path


@pytest.fixture(scope="session")
def infeasible_dataset_dir(tmp_path_factory):
    """A real dataset of 4 infeasible assemblies only (3-4 parts)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "infeasible"
    experts.generate_dataset(path, 4, experts.GenerationConfig(infeasible_fraction=1.0, max_parts=4), workers=1,
                             progress=False, seed=1, shard_size=4)
    return path


@pytest.fixture(scope="session")
def offset_dataset(offset_dataset_dir):
    import experts

    data = experts.load_dataset(offset_dataset_dir)
    assert data.robot.name == "iiwa7_offset"
    return data


@pytest.fixture(scope="session")
def heldout_validity(tiny_dataset):
    """``(model, train records, held-out records)``: a validity model fitted on 47 of the 60 real assemblies
    (split stratified by size and feasibility, seed 0)."""
    from agents import ValidityModelConfig
    from agents.validity_model import fit_validity_model

    train, test = tiny_dataset.split((0.75, 0.25), seed=0)
    model = fit_validity_model(train, ValidityModelConfig(**HELDOUT_VALIDITY_CONFIG), seed=0)
    return model, train, test


@pytest.fixture(scope="session")
def offset_policy(offset_dataset):
    """A policy trained (tiny budget) on ``iiwa7_offset`` records: relational network + validity model."""
    import agents

    return agents.train_bc(
        offset_dataset.feasible_only(), network=agents.network_config("relational", hidden_channels=16),
        train=agents.TrainConfig(epochs=1, progress=False),
        validity=agents.ValidityModelConfig(hidden=16, layers=1, epochs=1, min_steps=20))
