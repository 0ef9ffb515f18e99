"""Fixtures shared by the dataset (reading) and generation (writing) tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from experts import GenerationConfig, generate_dataset

SMALL_CONFIG = GenerationConfig(infeasible_fraction=0.25, min_parts=3, max_parts=6, seed=7, shard_size=8,
                                workers=1)


@pytest.fixture(scope="session")
def small_config() -> GenerationConfig:
    """The configuration of :func:`reference`: 25 % infeasible, 3..6 parts, seed 7, shards of 8, one worker."""
    return SMALL_CONFIG


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted 28-record run of ``small_config`` (shards of 8, 8, 8, 4)."""
    path = tmp_path_factory.mktemp("ds") / "ref"
    res = generate_dataset(path, 28, SMALL_CONFIG, progress=False)
    assert res.complete and res.shards_generated == 4 and res.num_records == 28
    return path

