"""GIFs of planned sequences: the arm carries each part down its validated descent (real MuJoCo rendering)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import t_joint_with_bracket
from PIL import Image, ImageSequence

from asp_gym.cli import main
from asp_gym.core import ValidityTable
from asp_gym.errors import EXIT_OUTPUT, EXIT_USAGE
from asp_gym.sim import render_sequence_gif
from asp_gym.sim.checker import PlacementChecker

# t_joint_with_bracket in canonical numbering: 0 = long profile, 1 = bracket, 2 = short profile. Its
# only complete valid order is 0, 1, 2: placing the short profile before the bracket blocks the bracket.
VALID = (0, 1, 2)
SMALL = {"width": 160, "height": 120, "frames_per_part": 4}


@pytest.fixture(scope="module")
def assembly():
    return t_joint_with_bracket()


@pytest.fixture(scope="module")
def table(assembly):
    return PlacementChecker().table(assembly)


def _frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(im)]


def _ghost_pixels(frame: np.ndarray) -> int:
    """Pixels of the translucent blue ghosts of unplaced parts (placed parts, the robot and the table are
    greyer: green - red < 20 for them in these scenes)."""
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    return int(((g - r >= 25) & (b - r >= 30)).sum())


def test_gif_of_a_valid_order(tmp_path, assembly, table):
    state = 0
    for a in VALID:
        assert table.is_valid(state, a)
        state |= 1 << a
    out = tmp_path / "new_dir" / "plan.gif"
    path = render_sequence_gif(assembly, VALID, out, fps=10, table=table, **SMALL)
    assert path == out and out.is_file()
    assert os.listdir(out.parent) == ["plan.gif"]  # no temporary file left behind
    frames = _frames(out)
    assert len(frames) == len(VALID) * SMALL["frames_per_part"]
    assert frames[0].shape == (SMALL["height"], SMALL["width"], 3)
    for i in range(len(frames) - 1):  # the arm moves in every frame
        assert np.abs(frames[i + 1] - frames[i]).max() > 0, f"frames {i} and {i + 1} are identical"
    # First frame: parts still pending are ghosts; last frame: every part placed, no ghost left.
    assert _ghost_pixels(frames[0]) > 20
    assert _ghost_pixels(frames[-1]) == 0


def test_gif_without_a_table_computes_it(tmp_path, assembly):
    out = tmp_path / "prefix.gif"
    render_sequence_gif(assembly, (0,), out, width=64, height=48, frames_per_part=4)
    assert len(_frames(out)) == 4


@pytest.mark.parametrize(
    ("sequence", "message"),
    [
        ((0, 2, 1), r"step 2 of the sequence \(part 1\) is not valid after parts \[0, 2\]: blocked by parts \[2\]"),
        ((1, 0, 2), r"step 0 of the sequence \(part 1\) is not valid as the first placement: unsupported"),
        ((0, 0), r"step 1 of the sequence \(part 0\).*already placed"),
        ((0, 7), r"step 1 of the sequence \(part 7\).*not a part"),
        ((), r"sequence is empty"),
    ],
)
def test_invalid_order_raises_and_writes_nothing(tmp_path, assembly, table, sequence, message):
    out = tmp_path / "sub" / "plan.gif"
    with pytest.raises(ValueError, match=message):
        render_sequence_gif(assembly, sequence, out, table=table, **SMALL)
    assert not out.parent.exists()


def test_bad_output_paths_fail_before_any_work(tmp_path, assembly):
    (tmp_path / "dir.gif").mkdir()
    (tmp_path / "a_file").write_text("x")
    cases = [
        (tmp_path, "must end in .gif"),
        (tmp_path / "dir.gif", "is a directory"),
        (tmp_path / "plan.txt", "must end in .gif"),
        (tmp_path / "a_file" / "plan.gif", "is a file, not a directory"),
    ]
    for path, message in cases:
        # An invalid order too: the path must be rejected first, before the table or any rendering.
        with pytest.raises(ValueError, match=message):
            render_sequence_gif(assembly, (0, 2, 1), path, **SMALL)
    assert sorted(os.listdir(tmp_path)) == ["a_file", "dir.gif"]


def test_bad_frame_settings(tmp_path, assembly, table):
    with pytest.raises(ValueError, match="frames_per_part"):
        render_sequence_gif(assembly, VALID, tmp_path / "a.gif", table=table, frames_per_part=2)
    with pytest.raises(ValueError, match="frame size"):
        render_sequence_gif(assembly, VALID, tmp_path / "a.gif", table=table, width=5000)
    assert not (tmp_path / "a.gif").exists()


def test_first_valid_order_searches_the_core(table):
    assert table.first_valid_order() == VALID
    # Two profiles that block each other: no complete order.
    stuck = ValidityTable(
        reachable=np.array([[True], [True]]),
        blocked_by=np.array([[0b10], [0b01]], dtype=np.int64),
        neighbours=np.array([0b10, 0b01], dtype=np.int64),
        first_allowed=np.array([True, True]),
    )
    assert stuck.first_valid_order() is None


def test_cli_render_gif(tmp_path, assembly, capsys):
    src = tmp_path / "a.json"
    src.write_text(assembly.to_json())
    out = tmp_path / "plan.gif"
    args = ["render", str(src), "--out", str(out), "--width", "160", "--height", "120", "--frames-per-part", "4"]
    assert main(args) == 0  # no --sequence: the first complete valid order
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "order 0,1,2" in printed and "12 frames" in printed
    assert len(_frames(out)) == 12
    cases = [
        (["--out", str(out), "--sequence", "0,x"], EXIT_USAGE, "--sequence must be comma-separated"),
        (["--out", str(tmp_path / "a.png"), "--sequence", "0,1,2"], EXIT_USAGE, "give --out a .gif"),
        (["--out", str(tmp_path / "a.txt")], EXIT_OUTPUT, "must end in .png (a still image) or .gif"),
        (["--out", str(tmp_path / "d.png")], EXIT_OUTPUT, "is a directory"),
        (["--out", str(tmp_path / "d.gif")], EXIT_OUTPUT, "is a directory"),
    ]
    (tmp_path / "d.png").mkdir()
    (tmp_path / "d.gif").mkdir()
    for flags, code, message in cases:
        assert main(["render", str(src), *flags]) == code
        err = capsys.readouterr().err
        assert err.startswith("asp-gym render: error: ") and err.count("\n") == 1 and message in err, err


def test_cli_bad_order_is_one_error_line(tmp_path, assembly):
    src = tmp_path / "a.json"
    src.write_text(assembly.to_json())
    out = tmp_path / "plan.gif"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    res = subprocess.run(
        [sys.executable, "-m", "asp_gym.cli", "render", str(src), "--out", str(out), "--sequence", "0,2,1"],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert res.returncode == EXIT_USAGE
    assert res.stderr.strip().splitlines() == [
        "asp-gym render: error: step 2 of the sequence (part 1) is not valid after parts [0, 2]: blocked by "
        "parts [2] (every reachable grasp variant touches one of them)"
    ]
    assert not out.exists()
