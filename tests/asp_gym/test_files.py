"""The one rule for outputs (asp_gym/files.py): an output never replaces an input file nor lands inside an
input directory, whatever the spelling of its path (relative, ``..``, a symlink, a hard link), and a file
path ending in ``/`` names no file. Nothing is created by a check."""

from __future__ import annotations

import os

import pytest

from asp_gym.errors import OutputPathError
from asp_gym.files import check_output_dir, check_output_file


@pytest.fixture
def inputs(tmp_path, monkeypatch):
    """``(dataset directory, checkpoint file)`` under the working directory ``tmp_path``."""
    monkeypatch.chdir(tmp_path)
    data = tmp_path / "d"
    data.mkdir()
    (data / "manifest.json").write_text("{}")
    ckpt = tmp_path / "bc.pt"
    ckpt.write_bytes(b"weights")
    return data, ckpt


def test_an_output_equal_to_an_input_file_is_refused_however_it_is_spelled(inputs, tmp_path):
    data, ckpt = inputs
    os.symlink(ckpt, tmp_path / "link.pt")
    os.link(ckpt, tmp_path / "hard.pt")
    for spelling in ("bc.pt", "./bc.pt", str(ckpt), "d/../bc.pt", "link.pt", "hard.pt"):
        with pytest.raises(OutputPathError, match=r"would overwrite the input bc\.pt; write it to another path"):
            check_output_file(spelling, "RL policy file", inputs=[data, "bc.pt"])
    assert ckpt.read_bytes() == b"weights"
    assert check_output_file("rl.pt", inputs=[data, "bc.pt", None]).name == "rl.pt"  # another file is fine


def test_an_output_inside_an_input_directory_is_refused(inputs, tmp_path):
    data, _ = inputs
    os.symlink(data, tmp_path / "alias")
    for spelling in ("d/manifest.json", "d/shard-00000.jsonl.gz", "d/sub/deeper/model.pt", "alias/model.pt",
                     "x/../d/model.pt", str(data / "model.pt")):
        with pytest.raises(OutputPathError, match=r"inside the input directory d and could damage it; write it "
                                                  r"to a path outside d"):
            check_output_file(spelling, "checkpoint", inputs=["d"])
    for spelling in ("d", "d/card", "alias/card"):
        with pytest.raises(OutputPathError, match="input directory d"):
            check_output_dir(spelling, "card directory", inputs=["d"])
    assert (data / "manifest.json").read_text() == "{}" and sorted(p.name for p in data.iterdir()) == ["manifest.json"]
    # a sibling whose name starts like the input is outside it
    assert check_output_file("d2/model.pt", inputs=["d"]).parent.name == "d2"
    assert check_output_dir("d2", inputs=["d"]).name == "d2"


@pytest.mark.parametrize("path, suffixes", [("newdir/", None), ("runs/model.pt/", None), ("anim.gif/", (".gif",))])
def test_a_path_ending_in_a_slash_names_no_file(tmp_path, monkeypatch, path, suffixes):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputPathError, match=r"ends in '/', so it names a directory; give the checkpoint a "
                                              r"file name, e.g. "):
        check_output_file(path, "checkpoint", suffixes=suffixes)
    assert list(tmp_path.iterdir()) == []
