"""Expert episodes exported as a Minari dataset (experts/minari_export.py): read back with
``minari.load_dataset``, the env spec and the Dict observation space restored, and every episode replayed
to success through the recovered env, step by step equal to what was stored."""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path

import minari
import numpy as np
import pytest
from read_only import cli_command, run_with_read_only

from agents.cli import main as cli_main
from asp_gym.errors import EXIT_OUTPUT, OutputPathError
from experts import DatasetError, episode_assembly, export_minari, load_dataset
from experts.dataset import Dataset
from experts.records import Record


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    """Minari's datasets root in the test's temporary directory."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def test_round_trip_replays_every_episode_to_success(reference, minari_root):
    feasible = [r for r in load_dataset(reference) if r.feasible]
    export_minari(reference, "asp_gym/expert-v0", sequences_per_assembly=2, seed=3)
    ds = minari.load_dataset("asp_gym/expert-v0")
    assert ds.total_episodes == 2 * len(feasible) and minari_root in Path(ds.spec.data_path).parents
    assert not [p for p in minari_root.rglob(".*")]  # no staging directory left behind
    assert ds.env_spec.id == "AssemblySeq-v0" and ds.env_spec.max_episode_steps == 24
    assert ds.env_spec.kwargs == {"min_parts": 3, "max_parts": 6, "robot": "iiwa7", "workspace_features": False}
    env = ds.recover_environment()
    assert ds.observation_space == env.observation_space and ds.action_space == env.action_space
    steps = 0
    for ep in ds.iterate_episodes():
        record = feasible[ep.id // 2]
        assembly = episode_assembly(ds, ep.id)
        assert assembly == record.assembly and len(ep) == record.num_parts
        obs, info = env.reset(options={"assembly": assembly})
        for key, value in obs.items():
            np.testing.assert_array_equal(ep.observations[key][0], value)
        np.testing.assert_array_equal(ep.infos["action_mask"][0], info["action_mask"])
        for t, action in enumerate(ep.actions):
            assert info["action_mask"][action] == 1
            obs, reward, terminated, truncated, info = env.step(int(action))
            for key, value in obs.items():
                np.testing.assert_array_equal(ep.observations[key][t + 1], value)
            np.testing.assert_array_equal(ep.infos["action_mask"][t + 1], info["action_mask"])
            assert (reward, terminated, truncated) == (ep.rewards[t], ep.terminations[t], ep.truncations[t])
            assert ep.infos["is_success"][t + 1] == info["is_success"]
        assert info["is_success"] and ep.terminations[-1] and not ep.truncations.any()
        assert ep.infos["action_mask"].dtype == np.int8 and ep.observations["part_mask"].dtype == np.int8
        steps += len(ep)
    assert steps == ds.total_steps


def test_same_seed_same_episodes(reference, minari_root):
    def actions(dataset_id: str, seed: int) -> list[list[int]]:
        export_minari(reference, dataset_id, sequences_per_assembly=2, seed=seed, workspace_features=True)
        return [ep.actions.tolist() for ep in minari.load_dataset(dataset_id).iterate_episodes()]

    a, b, c = actions("same-v0", 5), actions("same-v1", 5), actions("other-v0", 6)
    assert a == b and a != c
    ds = minari.load_dataset("same-v0")
    assert "part_workspace" in ds.observation_space.spaces and ds.env_spec.kwargs["workspace_features"]


def test_an_order_that_fails_in_the_env_is_refused_before_writing(reference, minari_root):
    # a record whose stored table lets an angle bracket go first: the env refuses that placement
    record = next(r for r in load_dataset(reference) if r.feasible and not all(r.table.first_allowed))
    raw = copy.deepcopy(record.to_json())
    n, k = record.num_parts, raw["table"]["variants"]
    bracket = int(np.flatnonzero(~np.asarray(record.table.first_allowed))[0])
    raw["table"].update(reachable=[(1 << k) - 1] * n, blocked_by=[[0] * k for _ in range(n)],
                        neighbours=[((1 << n) - 1) & ~(1 << i) for i in range(n)],
                        first_allowed=[int(i == bracket) for i in range(n)])
    raw["num_sequences"] = str(math.factorial(n - 1))
    tampered = Dataset([Record(raw, "tampered.jsonl:1")])
    with pytest.raises(DatasetError, match="tampered.jsonl:1: the expert order .* does not complete"):
        export_minari(tampered, "tampered-v0")
    assert not (minari_root / "tampered-v0").exists()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"dataset_id": "no version"}, "not a Minari dataset id"),
    ({"sequences_per_assembly": 0}, "sequences_per_assembly=0"),
    ({"seed": -1}, "seed=-1"),
    ({"author": 3}, "author=3"),
])
def test_bad_arguments_are_refused(reference, minari_root, kwargs, match):
    kwargs = {"dataset_id": "bad-v0", **kwargs}
    with pytest.raises(ValueError, match=match):
        export_minari(reference, **kwargs)
    assert not (minari_root / "bad-v0").exists()


def test_cli_exports_and_refuses_an_existing_id(reference, minari_root, capsys):
    assert cli_main(["export-minari", str(reference), "asp_gym/cli-v0", "--no-progress", "--author", "me"]) == 0
    assert "asp_gym/cli-v0: 21 episodes" in capsys.readouterr().out
    assert minari.load_dataset("asp_gym/cli-v0").storage.metadata["author"] == {"me"}
    assert cli_main(["export-minari", str(reference), "asp_gym/cli-v0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("asp-gym export-minari: error: dataset_id='asp_gym/cli-v0': a Minari dataset exists")
    assert err.count("\n") == 1


def _staging(root: Path, name: str, owner: dict | None, age_s: float = 0.0) -> Path:
    """A staging directory as a killed export leaves it: a 1 MiB HDF5 file being written, maybe an owner."""
    folder = root / f".asp_gym-export-{name}"
    (folder / "asp_gym" / "expert-v0" / "data").mkdir(parents=True)
    data = folder / "asp_gym" / "expert-v0" / "data" / "main_data.hdf5"
    data.write_bytes(b"\0" * (1 << 20))
    if owner is not None:
        (folder / ".owner.json").write_text(json.dumps(owner))
    if age_s:
        old = time.time() - age_s
        for p in [*folder.rglob("*"), folder]:
            os.utime(p, (old, old), follow_symlinks=False)
    return folder


def test_the_next_export_removes_what_a_killed_one_left_and_nothing_live(reference, minari_root):
    minari_root.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()  # reaped: its pid names no process
    host, me = socket.gethostname(), os.getpid()
    stale = [
        _staging(minari_root, "dead", {"host": host, "pid": dead.pid, "start": None}),
        _staging(minari_root, "legacy", None, age_s=2 * 3600),  # no owner (older asp_gym), untouched for 2 h
    ]
    live = [
        _staging(minari_root, "live", {"host": host, "pid": me, "start": None}),
        _staging(minari_root, "fresh", None),  # no owner yet, but just written to
        _staging(minari_root, "remote", {"host": host + "-elsewhere", "pid": dead.pid, "start": None}),
    ]
    if Path("/proc/self/stat").exists():  # a pid reused by another process is not the export that died
        stale.append(_staging(minari_root, "reused", {"host": host, "pid": me, "start": "0"}))
    (minari_root / ".unrelated").mkdir()
    export_minari(reference, "clean-v0")
    assert not any(p.exists() for p in stale)
    assert all((p / "asp_gym" / "expert-v0" / "data" / "main_data.hdf5").stat().st_size == 1 << 20 for p in live)
    assert (minari_root / ".unrelated").is_dir() and minari.load_dataset("clean-v0").total_episodes == 21


def test_a_read_only_minari_root_is_refused_before_the_replay(reference, tmp_path):
    root = tmp_path / "minari"
    root.mkdir()
    res = run_with_read_only(root, cli_command("experts.minari_cli", "export-minari", str(reference), "ro-v0"),
                             env={"MINARI_DATASETS_PATH": str(root)})
    assert res.returncode == EXIT_OUTPUT, res.stderr
    assert res.stderr == (f"asp-gym export-minari: error: {root}: the Minari datasets root is not writable (set "
                          "MINARI_DATASETS_PATH to another directory)\n")  # one line: no replay progress bar
    assert list(root.iterdir()) == []


def test_a_minari_root_inside_the_source_dataset_is_refused(reference, tmp_path, monkeypatch):
    data = shutil.copytree(reference, tmp_path / "d")
    names = sorted(p.name for p in data.iterdir())
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(data / "minari"))
    with pytest.raises(OutputPathError, match=r"the Minari datasets root would be written inside the input "
                                              r"directory .*d and could damage it"):
        export_minari(data, "inside-v0")
    assert sorted(p.name for p in data.iterdir()) == names and len(load_dataset(data)) == 28
