"""Benchmark suites (experts.suites, suite_specs, suite_hash, suite_card, suites_cli): the shipped spec,
reserved seeds, disjoint splits, committed hashes, the cache (resume, atomic rename, damage), the CLI."""

from __future__ import annotations

import dataclasses
import gzip
import json
import os
import re
from pathlib import Path

import pytest

import experts
from asp_gym.sim.robot import DEFAULT_ROBOT
from experts import DatasetError, generate_dataset, load_dataset
from experts.suite_card import suite_card
from experts.suite_hash import assembly_hash, content_hash
from experts.suite_specs import RESERVED_SEEDS, SPEC_DIR, get_suite, suite_names
from experts.suites import split_hashes, suite_dir

REPO = Path(__file__).resolve().parents[2]
SPLITS = ("train", "val", "test", "test-large", "test-robot", "test-infeasible")

# A tiny suite for fast tests. Its seeds are the last two of the reserved block (no shipped suite uses them);
# TINY_HASHES were computed once with asp_gym 0.1.0 and must not change.
TINY_SEEDS = (7_000_998, 7_000_999)
TINY_HASHES = {"a": "035c394a7e2b088a3248e8859503faa4a40dc43629790d442ad3ea6c4e59701a",
               "b": "1fe38cfe334da82c23619333077e77dbe907fa4dd1b92f430fe1a6edbf15cca8"}


def _tiny_spec(tmp_path: Path, hashes: dict[str, str | None] | None = None) -> Path:
    hashes = TINY_HASHES if hashes is None else hashes
    base = {"min_parts": 3, "max_parts": 4, "infeasible_fraction": 0.5, "robot": "iiwa7", "shard_size": 3}
    spec = {"format": "asp_gym.suite", "format_version": 1, "name": "tiny-v0", "asp_gym_version": "0.1.0",
            "description": "six plus four assemblies",
            "splits": {"a": {"num_assemblies": 6, "config": {**base, "seed": TINY_SEEDS[0]}, "sha256": hashes["a"]},
                       "b": {"num_assemblies": 4, "config": {**base, "seed": TINY_SEEDS[1]}, "sha256": hashes["b"]}}}
    path = tmp_path / "tiny-v0.json"
    path.write_text(json.dumps(spec), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------- the spec
def test_the_shipped_flat_suite_has_the_six_splits_with_their_sizes_robot_and_balance():
    assert "flat-v0" in suite_names()
    s = experts.get_suite("flat-v0")
    assert tuple(s.splits) == SPLITS
    for name in ("train", "val", "test", "test-robot", "test-infeasible"):
        assert (s.split(name).config.min_parts, s.split(name).config.max_parts) == (3, 7)
    assert (s.split("test-large").config.min_parts, s.split("test-large").config.max_parts) == (8, 15)
    assert s.split("test-robot").config.robot != DEFAULT_ROBOT
    assert {s.split(n).config.robot for n in SPLITS if n != "test-robot"} == {DEFAULT_ROBOT}
    assert s.split("test-infeasible").config.infeasible_fraction == 0.5
    assert s.split("test-infeasible").num_assemblies % 2 == 0


def test_every_shipped_split_has_a_reserved_seed_of_its_own_and_committed_hashes():
    seeds = []
    for name in suite_names():
        for sp in get_suite(name).splits.values():
            assert sp.config.seed in RESERVED_SEEDS and sp.config.workers is None
            assert re.fullmatch(r"[0-9a-f]{64}", sp.sha256 or "") and re.fullmatch(r"[0-9a-f]{64}",
                                                                                     sp.first_shard_sha256 or "")
            seeds.append(sp.config.seed)
    assert len(seeds) == len(set(seeds)) and not set(seeds) & set(TINY_SEEDS)


@pytest.mark.parametrize(("change", "match"), [
    ({"seed": 5}, r"config.seed=5: must be a reserved suite seed in \[7000000, 7001000\)"),
    ({"workers": 2}, "unknown or not allowed: workers"),
    ({"robot": "ur5"}, "unknown robot 'ur5'"),
    ({"shard_size": None}, "shard_size"),
])
def test_a_bad_split_config_is_refused_naming_the_file_split_and_field(tmp_path, change, match):
    spec = json.loads(_tiny_spec(tmp_path).read_text())
    spec["splits"]["a"]["config"].update(change)
    (tmp_path / "bad.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match=match) as exc:
        get_suite(tmp_path / "bad.json")
    assert "bad.json: split 'a'" in str(exc.value) and "\n" not in str(exc.value)


def test_a_missing_config_field_and_a_shared_seed_are_refused(tmp_path):
    spec = json.loads(_tiny_spec(tmp_path).read_text())
    del spec["splits"]["a"]["config"]["infeasible_fraction"]
    (tmp_path / "bad.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="config: missing: infeasible_fraction"):
        get_suite(tmp_path / "bad.json")
    spec = json.loads(_tiny_spec(tmp_path).read_text())
    spec["splits"]["b"]["config"]["seed"] = TINY_SEEDS[0]
    (tmp_path / "bad.json").write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="two splits share a seed"):
        get_suite(tmp_path / "bad.json")


def test_unknown_suites_and_splits_list_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown suite 'flat-v9'; shipped suites: flat-v0, frames3d-v0"):
        experts.load_suite("flat-v9", "test")
    with pytest.raises(ValueError, match=r"unknown split 'tests'; splits: train, val, test, test-large"):
        experts.load_suite("flat-v0", "tests")


def test_the_shipped_cards_are_the_ones_their_specs_give():
    for name in suite_names():
        assert (SPEC_DIR / f"{name}.md").read_text(encoding="utf-8") == suite_card(name), (
            f"regenerate with: asp-gym suite {name} --card experts/suite_data/{name}.md")
    card = suite_card("flat-v0")
    for sp in get_suite("flat-v0").splits.values():
        assert sp.sha256 in card and str(sp.config.seed) in card
    assert "`iiwa14` at (0, 0, 0) m" in card


def test_pyproject_ships_the_suite_specs_and_cards_as_package_data():
    text = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(r'^experts = \[.*"suite_data/\*\.json".*"suite_data/\*\.md"', text, re.M)


# ---------------------------------------------------------------------------------------- reserved seeds
_SEED_PATTERNS = (
    re.compile(r"seed\w*\"?\s*[=:]\s*(\d[\d_]*)", re.I),  # seed=3, "seed": 3, base_seed: 3
    re.compile(r"--seed\w*[ =](\d[\d_]*)"),  # --seed 3
    re.compile(r"seeds?\w*\"?\s*[=:]\s*[\(\[]([\d_,\s]+)[\)\]]", re.I),  # seeds=(0, 1, 2)
)
_SCANNED = ("*.py", "*.md", "*.json", "*.toml", "*.cfg", "*.yaml", "*.yml", "*.sh", "Makefile")
_SUITE_FILES = {"experts/suite_specs.py", "tests/experts/test_experts_suites.py"}


def _literal_seeds(text: str) -> set[int]:
    out: set[int] = set()
    for pat in _SEED_PATTERNS:
        for m in pat.finditer(text):
            out.update(int(x.replace("_", "")) for x in re.findall(r"\d[\d_]*", m.group(1)))
    return out


def test_the_seed_scanner_finds_each_spelling():
    assert _literal_seeds('seed=3, "seed": 7_000_001, --seed 12 --seeds 4; seeds=(0, 1, 2) x.seed') == {
        3, 7_000_001, 12, 4, 0, 1, 2}


def _suite_split_seeds_read_by(rel: str, text: str) -> set[int]:
    """The split seeds of the shipped suites that a committed result file names as its data (``"suite": NAME``):
    a benchmark that scores or trains on a suite split records that split's seed, which is no development seed."""
    if not rel.startswith("benchmarks/results/"):
        return set()
    from experts.suite_specs import get_suite, suite_names

    return {sp.config.seed for name in suite_names() if f'"suite": "{name}"' in text
            for sp in get_suite(name).splits.values()}


def test_no_development_seed_is_a_reserved_suite_seed():
    dev: dict[int, str] = {}
    for pattern in _SCANNED:
        for f in REPO.rglob(pattern):
            rel = f.relative_to(REPO).as_posix()
            if rel.split("/")[0] in {".venv", "runs", ".git"} or rel in _SUITE_FILES or rel.startswith(
                    "experts/suite_data/"):
                continue
            text = f.read_text(encoding="utf-8", errors="replace")
            for s in _literal_seeds(text) - _suite_split_seeds_read_by(rel, text):
                if not (rel.startswith("tests/") and s in TINY_SEEDS):  # tiny test suites take these two
                    dev.setdefault(s, rel)
    assert {0, 1, 2, 7} <= set(dev)  # the scan sees the development seeds (tests, benchmarks, README)
    clash = {s: f for s, f in dev.items() if s in RESERVED_SEEDS}
    assert not clash, f"development seeds inside the suites' reserved range: {clash}"


# ---------------------------------------------------------------------------------------- first shards
@pytest.fixture(scope="module")
def first_shards(tmp_path_factory) -> dict[str, object]:
    """The first shard of every split of every shipped suite (as load_suite would generate it; keys
    ``suite/split``), and 100 records of two development datasets."""
    root = tmp_path_factory.mktemp("first")
    out = {}
    for name in suite_names():
        for sp in get_suite(name).splits.values():
            where = root / name / sp.name
            generate_dataset(where, sp.num_assemblies, config=dataclasses.replace(sp.config, workers=1),
                             progress=False, max_new_shards=1)
            out[f"{name}/{sp.name}"] = load_dataset(where, allow_incomplete=True)
    # the README's runs/data/default20k (seed 0, the default mix) and benchmarks' natural2k (seed 2, natural mix)
    for seed, frac in ((0, 0.1), (2, None)):
        dev = experts.GenerationConfig(infeasible_fraction=frac, seed=seed, shard_size=100, workers=1)
        generate_dataset(root / f"dev{seed}", 100, config=dev, progress=False)
        out[f"development seed {seed}"] = load_dataset(root / f"dev{seed}")
    return out


@pytest.mark.parametrize("suite", suite_names())
def test_the_committed_first_shard_hashes_are_what_this_code_generates(first_shards, suite):
    s = get_suite(suite)
    got = {n: content_hash(first_shards[f"{suite}/{n}"]) for n in s.splits}
    assert got == {n: s.split(n).first_shard_sha256 for n in s.splits}
    assert all(len(first_shards[f"{suite}/{n}"]) == s.split(n).first_shard_size for n in s.splits)


def test_the_first_shards_are_disjoint_by_assembly_across_splits_and_development_data(first_shards):
    seen: dict[str, str] = {}
    for name, ds in first_shards.items():
        hashes = [assembly_hash(r) for r in ds]
        assert len(set(hashes)) == len(hashes), f"{name} repeats an assembly"
        clash = {seen[h] for h in hashes if h in seen}
        assert not clash, f"{name} shares assemblies with {clash}"
        seen.update(dict.fromkeys(hashes, name))


# ---------------------------------------------------------------------------------------- the cache
def test_a_tiny_suite_generates_once_into_its_cache_with_the_fixed_hashes(tmp_path):
    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    ds = experts.load_suite(spec, "a", root=root, workers=1, progress=False)
    final = root / "tiny-v0" / "a"
    assert ds.path == final == suite_dir(spec, "a", root) and len(ds) == 6
    assert [r.index for r in ds] == list(range(6)) and sorted(p.name for p in final.parent.iterdir()) == ["a"]
    assert content_hash(ds) == TINY_HASHES["a"] and sum(r.feasible for r in ds) == 3
    assert [r.to_json() for r in ds] == [r.to_json() for r in load_dataset(final)]  # what load_dataset gives
    stamp = {p.name: p.stat().st_mtime_ns for p in final.iterdir()}
    again = experts.load_suite(spec, "a", root=root, progress=False)  # from the cache: nothing rewritten
    assert {p.name: p.stat().st_mtime_ns for p in final.iterdir()} == stamp
    assert content_hash(again) == TINY_HASHES["a"]
    assert split_hashes(spec, "b", root=root, workers=1, progress=False)["sha256"] == TINY_HASHES["b"]


def test_the_same_spec_gives_the_same_hash_with_any_number_of_workers(tmp_path):
    spec = _tiny_spec(tmp_path)
    one = experts.load_suite(spec, "a", root=tmp_path / "one", workers=1, progress=False)
    two = experts.load_suite(spec, "a", root=tmp_path / "two", workers=2, progress=False)
    assert content_hash(one) == content_hash(two) == TINY_HASHES["a"]
    assert [assembly_hash(r) for r in one] == [assembly_hash(r) for r in two]


def test_the_default_root_is_the_user_cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert suite_dir("flat-v0", "test") == tmp_path / "xdg" / "asp_gym" / "suites" / "flat-v0" / "test"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert suite_dir("flat-v0", "val") == tmp_path / "home" / ".cache" / "asp_gym" / "suites" / "flat-v0" / "val"


def test_an_interrupted_generation_is_resumed_and_only_then_renamed(tmp_path):
    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    sp = get_suite(spec).split("a")
    partial = root / "tiny-v0" / ".a.partial"
    res = generate_dataset(partial, sp.num_assemblies, config=dataclasses.replace(sp.config, workers=1),
                           progress=False, max_new_shards=1)  # as if killed after one of two shards
    assert not res.complete
    ds = experts.load_suite(spec, "a", root=root, progress=False)
    assert content_hash(ds) == TINY_HASHES["a"] and not partial.exists() and ds.path == root / "tiny-v0" / "a"


def test_a_signal_during_generation_says_how_to_continue_the_split(tmp_path, monkeypatch):
    import signal

    import experts.generate as gen

    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    real = gen.generate_dataset

    def one_shard_then_sigterm(path, num, config, **kw):
        res = real(path, num, config, **{**kw, "max_new_shards": 1})
        raise gen.GenerationInterrupted("generation stopped", int(signal.SIGTERM), res)

    monkeypatch.setattr(gen, "generate_dataset", one_shard_then_sigterm)
    with pytest.raises(gen.GenerationInterrupted) as exc:
        experts.load_suite(spec, "a", root=root, workers=1, progress=False)
    partial = root / "tiny-v0" / ".a.partial"
    assert str(exc.value) == (f"suite tiny-v0 split 'a': generation stopped by a signal; 1 of 2 shards are kept "
                              f"in {partial}; load the split again to continue")
    assert exc.value.exit_code == 128 + int(signal.SIGTERM)
    monkeypatch.setattr(gen, "generate_dataset", real)
    assert content_hash(experts.load_suite(spec, "a", root=root, progress=False)) == TINY_HASHES["a"]


def test_a_fresh_split_that_differs_from_its_hash_is_refused_and_not_renamed(tmp_path):
    spec = _tiny_spec(tmp_path, {"a": "0" * 64, "b": None})
    with pytest.raises(DatasetError) as exc:
        experts.load_suite(spec, "a", root=tmp_path / "c", workers=1, progress=False)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("suite tiny-v0 split 'a': content hash " + TINY_HASHES["a"])
    assert "differs from the committed " + "0" * 64 in msg and "generates different data" in msg
    assert not (tmp_path / "c" / "tiny-v0" / "a").exists() and (tmp_path / "c" / "tiny-v0" / ".a.partial").exists()
    with pytest.raises(DatasetError, match="split 'b': the spec .* has no committed sha256; fix it with"):
        experts.load_suite(spec, "b", root=tmp_path / "c", workers=1, progress=False)
    assert not (tmp_path / "c" / "tiny-v0" / ".b.partial").exists()  # refused before generating


def _rewrite_shard(split_dir: Path, change) -> None:
    """Apply ``change`` to the first record of the first shard and rewrite the shard and its manifest sha256
    consistently (so only the content hash can tell)."""
    import hashlib

    m = json.loads((split_dir / "manifest.json").read_text())
    entry = m["shards"][0]
    lines = gzip.decompress((split_dir / entry["file"]).read_bytes()).decode().splitlines()
    rec = json.loads(lines[0])
    change(rec)
    lines[0] = json.dumps(rec)
    data = gzip.compress(("\n".join(lines) + "\n").encode(), mtime=0)
    (split_dir / entry["file"]).write_bytes(data)
    entry["sha256"] = hashlib.sha256(data).hexdigest()
    (split_dir / "manifest.json").write_text(json.dumps(m))


def test_a_cache_changed_consistently_gives_the_one_line_hash_error(tmp_path, capsys):
    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    final = experts.load_suite(spec, "a", root=root, workers=1, progress=False).path
    _rewrite_shard(final, lambda rec: rec["assembly"]["parts"][0].update(name="moved"))
    with pytest.raises(DatasetError) as exc:
        experts.load_suite(spec, "a", root=root, progress=False)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("suite tiny-v0 split 'a': content hash ")
    assert f"differs from the committed {TINY_HASHES['a']}; delete {final} and load the split again" in msg
    from agents.cli import main

    assert main(["suite", str(spec), "a", "--root", str(root), "--no-progress"]) == 4
    err = capsys.readouterr().err
    assert err.startswith("asp-gym suite: error: suite tiny-v0 split 'a': content hash") and err.count("\n") == 1


def test_a_damaged_shard_gives_a_one_line_error_naming_the_split(tmp_path):
    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    final = experts.load_suite(spec, "a", root=root, workers=1, progress=False).path
    shard = final / "shard-00000.jsonl.gz"
    shard.write_bytes(shard.read_bytes()[:-5])
    with pytest.raises(DatasetError) as exc:
        experts.load_suite(spec, "a", root=root, progress=False)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"suite tiny-v0 split 'a': the cached copy in {final} is damaged (")
    assert msg.endswith(f"delete {final} and load the split again to regenerate it")


# ---------------------------------------------------------------------------------------- CLI, card, Minari
def test_cli_prints_the_loaded_split_and_the_hashes(tmp_path, capsys):
    from agents.cli import main

    spec, root = _tiny_spec(tmp_path), tmp_path / "cache"
    assert main(["suite", str(spec), "a", "--root", str(root), "--workers", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out == (f"tiny-v0/a: 6 assemblies (3 feasible, 3 infeasible), 3-4 parts, robot iiwa7, sha256 "
                   f"{TINY_HASHES['a']} (matches the spec), cached in {root / 'tiny-v0' / 'a'}\n")
    assert main(["suite", str(spec), "--root", str(root), "--workers", "1", "--no-progress", "--print-hash"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert {k: v["sha256"] for k, v in printed.items()} == TINY_HASHES
    card = tmp_path / "tiny.md"
    assert main(["suite", str(spec), "--card", str(card)]) == 0
    assert card.read_text() == suite_card(spec) and "| `a` | 6 | 3 | 3 | 50% | 3-4, uniform draws |" in suite_card(spec)
    assert main(["suite", str(spec)]) == 2
    assert "name a split to load (a, b)" in capsys.readouterr().err


def test_a_split_exports_to_minari_with_the_suite_in_its_id_and_description(tmp_path, monkeypatch, capsys):
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    spec = _tiny_spec(tmp_path)
    m = experts.export_suite_minari(spec, "a", root=tmp_path / "cache")
    assert m.id == "asp_gym/tiny-a-v0" and m.total_episodes == 3
    assert "split 'a' of the asp_gym benchmark suite tiny-v0" in m.storage.metadata["description"]
    from agents.cli import main

    assert main(["suite", str(spec), "b", "--root", str(tmp_path / "cache"), "--minari", "--no-progress"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("asp_gym/tiny-b-v0: 2 episodes, ")


def test_cli_writes_the_dataset_card_of_a_loaded_split(tmp_path, capsys):
    from agents.cli import main

    spec, cards = _tiny_spec(tmp_path), tmp_path / "cards"
    assert main(["suite", str(spec), "a", "--root", str(tmp_path / "cache"), "--split-cards", str(cards),
                 "--no-progress"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"wrote {cards / 'a' / 'card.md'}"
    card = (cards / "a" / "card.md").read_text()
    assert "| assemblies | 6 | 6 |" in card and "| feasible | 3 | 3 |" in card


# ---------------------------------------------------------------------------------------- the full splits
@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("ASP_GYM_SUITE_FULL") != "1",
                    reason="regenerates every split of every suite (18,600 assemblies, minutes on 2 cores): `make suite-check`; "
                           "the first shard of every split is checked in every run")
def test_the_full_splits_have_their_committed_hashes_and_share_no_assembly(tmp_path):
    seen: dict[str, str] = {}
    for suite in suite_names():
        s = get_suite(suite)
        for name in s.splits:
            ds = experts.load_suite(s, name, root=tmp_path, workers=2, progress=False)  # checks the committed hash
            assert len(ds) == s.split(name).num_assemblies
            hashes = {assembly_hash(r) for r in ds}
            assert len(hashes) == len(ds) and not hashes & set(seen), f"{suite}/{name}"
            seen.update(dict.fromkeys(hashes, f"{suite}/{name}"))
