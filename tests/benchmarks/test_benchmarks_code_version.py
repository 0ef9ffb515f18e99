"""The job caches hold the library's code version (benchmarks/code_version.py): a result stored by other
code is recomputed, one stored by the same code is reused."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import _common, code_version

    return SimpleNamespace(C=_common, V=code_version)


def _package(root: Path) -> Path:
    pkg = root / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("x = 1\n")
    (pkg / "sub" / "model.xml").write_text("<mujoco/>\n")
    (pkg / "README.md").write_text("not code\n")
    return pkg


def test_the_digest_changes_with_any_source_file_and_nothing_else(bench, tmp_path):
    pkg = _package(tmp_path / "a")
    first = bench.V.sources_digest([pkg])
    assert len(first) == 16 and bench.V.sources_digest([pkg]) == first
    assert bench.V.sources_digest([_package(tmp_path / "b")]) == first  # where it is installed does not count
    (pkg / "README.md").write_text("edited\n")
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "stale.py").write_text("y = 2\n")
    assert bench.V.sources_digest([pkg]) == first  # neither documents nor caches
    changes = [lambda: (pkg / "__init__.py").write_text("x = 2\n"),
               lambda: (pkg / "sub" / "model.xml").write_text("<mujoco model='m'/>\n"),
               lambda: (pkg / "sub" / "new.py").write_text(""),
               lambda: (pkg / "sub" / "new.py").rename(pkg / "sub" / "renamed.py")]
    seen = {first}
    for change in changes:
        change()
        digest = bench.V.sources_digest([pkg])
        assert digest not in seen
        seen.add(digest)


def test_the_installed_library_has_one_version(bench):
    import asp_gym

    v = bench.V.code_version()
    assert v == {"asp_gym": asp_gym.__version__, "sources": v["sources"]} and len(v["sources"]) == 16
    roots = [ROOT / name for name in bench.V.LIBRARY_PACKAGES]
    assert v["sources"] == bench.V.sources_digest(roots)  # these tests run on the checkout's packages


def test_a_job_of_other_code_is_recomputed(bench, tmp_path, monkeypatch):
    args = SimpleNamespace(out=str(tmp_path), only="", report_only=False)
    calls = []

    def job():
        calls.append(1)
        return {"value": len(calls)}

    assert bench.C.cached_job(args, "j", {"n": 1}, job) == {"value": 1}
    stored = json.loads((tmp_path / "jobs" / "j.json").read_text())
    assert stored["key"] == {"n": 1, "code": bench.V.code_version()}
    assert bench.C.cached_job(args, "j", {"n": 1}, job) == {"value": 1} and len(calls) == 1  # same code: reused
    monkeypatch.setattr(bench.V, "code_version", lambda: {"asp_gym": "0.1.0", "sources": "0" * 16})
    assert bench.C.cached_job(args, "j", {"n": 1}, job) == {"value": 2}  # other code: recomputed
    args.report_only = True
    monkeypatch.undo()
    monkeypatch.syspath_prepend(str(ROOT))
    assert bench.C.cached_job(args, "j", {"n": 1}, job) is None  # stored by the other code: not reused
