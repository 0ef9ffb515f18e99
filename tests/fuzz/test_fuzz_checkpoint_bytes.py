"""Fuzzing checkpoints (issue 10): damaged bytes or hostile payload values either load or raise
CheckpointError (a ValueError) naming the file -- never another exception, never code execution -- and a
save that fails leaves the previous checkpoint intact."""

from __future__ import annotations

import pickle
import tempfile
from pathlib import Path

import pytest
import torch
from fuzz_strategies import fuzz_settings, json_values, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from agents import BCPolicy, network_config
from agents.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from agents.model import GraphAssemblyNetwork
from asp_gym.errors import OutputPathError


class _Checkpoint(tuple):
    """``(path, bytes, field paths)`` with a short repr (hypothesis prints the arguments of a failure)."""

    def __repr__(self) -> str:
        return f"<checkpoint {self[0]}>"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> _Checkpoint:
    """A real (tiny) policy checkpoint: its path, bytes, and the payload's field paths (but the weights)."""
    pol = BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)))
    path = pol.save(tmp_path_factory.mktemp("fuzz-ckpt") / "m.pt", meta={"dataset": "none"})
    return _Checkpoint((path, path.read_bytes(), _payload_paths(torch.load(path, weights_only=True))))


class _Boom:
    def __reduce__(self):
        return (exec, ("raise SystemExit('pickled code ran')",))


def _payload_paths(doc, prefix=()):
    out = [list(prefix)]
    if isinstance(doc, dict) and len(prefix) < 3:
        for k, v in doc.items():
            if k != "state_dict":
                out += _payload_paths(v, (*prefix, k))
    return out


def _set(doc, path, value):
    if not path:
        return value
    return {**doc, path[0]: _set(doc[path[0]], path[1:], value)}


def _check(path: Path) -> None:
    try:
        load_checkpoint(path)
    except CheckpointError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc), str(exc)
    try:
        BCPolicy.load(path)
    except ValueError:  # documented: a CheckpointError, or BCPolicy's own check of a stored value
        pass


@fuzz_settings(0.4)
@given(data=st.data())
def test_damaged_checkpoint_bytes_load_or_raise_checkpoint_error(checkpoint, data):
    _, blob, _ = checkpoint
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.pt"
        path.write_bytes(data.draw(mutated_bytes(blob, max_edits=6)))
        _check(path)


@fuzz_settings(0.2)
@given(data=st.data())
def test_hostile_payload_values_raise_checkpoint_error(checkpoint, data):
    src, _, fields = checkpoint
    payload = torch.load(src, weights_only=True)
    where = data.draw(st.sampled_from(fields))
    value = data.draw(json_values | st.sampled_from([_Boom(), torch.zeros(2), b"\x00", {1: 2}]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.pt"
        try:
            torch.save(_set(payload, where, value), path)
        except (pickle.PicklingError, TypeError, AttributeError, RuntimeError):
            return
        _check(path)  # a SystemExit from _Boom would fail the test: nothing unpickled runs


@fuzz_settings(0.2)
@given(layout=st.lists(st.sampled_from(["dir", "file", "missing"]), min_size=1, max_size=3), fail=st.booleans())
def test_saving_is_checked_first_and_atomic(checkpoint, monkeypatch, layout, fail):
    model = GraphAssemblyNetwork(network_config("thesis", hidden_channels=8))
    _, blob, _ = checkpoint
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        target = root
        for kind in layout:  # a path through directories, files (old checkpoints) and missing entries
            target = target / kind
            if target.parent.is_dir() and kind == "dir":
                target.mkdir()
            elif target.parent.is_dir() and kind == "file":
                target.write_bytes(blob)

        def snapshot() -> dict:
            return {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}

        before = snapshot()
        if fail:  # the disk fills up half-way through the write
            def broken(obj, f, *args, **kwargs):
                Path(f).write_bytes(b"partial")
                raise OSError(28, "No space left on device")

            monkeypatch.setattr(torch, "save", broken)
        saved = False
        try:
            save_checkpoint(target, model)
            saved = True
        except OutputPathError:  # refused up front: a directory, or under a file
            assert target.is_dir() or any(p.is_file() for p in target.parents)
        except OSError as exc:
            assert fail and exc.errno == 28
        finally:
            monkeypatch.undo()
        after = snapshot()
        if saved:
            assert not fail and load_checkpoint(target)[1]["format"] == "asp_gym.bc"
            before.pop(target, None)
            after.pop(target)
        assert after == before  # nothing partial left behind; an old checkpoint is intact unless replaced
