"""The benchmarks' model cache (benchmarks/model_cache.py): a model file is reused only with the key it was
built under (settings and library code), in the job cache's record format."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cache(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import code_version, model_cache

    return model_cache, code_version


def test_a_model_is_rebuilt_when_its_settings_or_the_code_change(cache, tmp_path, monkeypatch):
    model_cache, code_version = cache
    built = []

    def make(path: Path) -> str:
        built.append(path)
        path.write_text(f"model {len(built)}")
        return f"model {len(built)}"

    def get(key):
        return model_cache.cached_file(tmp_path, "train5/relational", key, make, lambda p: p.read_text())

    assert get({"epochs": 1}) == "model 1"
    record = json.loads((tmp_path / "models" / "train5" / "relational.json").read_text())
    assert record["key"] == {"epochs": 1, "code": code_version.code_version()}
    assert record["result"]["file"] == "relational.pt" and record["result"]["seconds"] >= 0
    assert get({"epochs": 1}) == "model 1" and len(built) == 1  # reused (loaded from the file)
    assert get({"epochs": 2}) == "model 2"  # other settings
    (tmp_path / "models" / "train5" / "relational.pt").unlink()
    assert get({"epochs": 2}) == "model 3"  # the file is gone
    monkeypatch.setattr(code_version, "code_version", lambda: {"asp_gym": "0", "sources": "0" * 16})
    assert get({"epochs": 2}) == "model 4"  # other code
    assert built == [tmp_path / "models" / "train5" / "relational.pt"] * 4


def test_a_failed_build_leaves_no_record(cache, tmp_path):
    model_cache, _ = cache

    def make(path: Path):
        raise RuntimeError("training failed")

    with pytest.raises(RuntimeError, match="training failed"):
        model_cache.cached_file(tmp_path, "m", {"k": 1}, make, lambda p: p.read_text())
    assert not (tmp_path / "models" / "m.json").exists()
