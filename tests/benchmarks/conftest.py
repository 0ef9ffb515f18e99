"""Fixtures of the benchmark smoke tests (conftest fixtures do not cross directories, so the dataset
fixture of ``tests/agents/conftest.py`` is repeated here)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_dataset_dir(tmp_path_factory):
    """A real 60-assembly expert dataset on disk (MuJoCo checks; a few seconds)."""
    import experts

    path = tmp_path_factory.mktemp("data") / "tiny"
    experts.generate_dataset(path, 60, workers=1, progress=False, seed=3, shard_size=30)
    return path
