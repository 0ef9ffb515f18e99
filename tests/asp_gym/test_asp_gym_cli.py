import argparse
import io
import json
import signal
import warnings

import pytest
from helpers import t_joint_with_bracket
from PIL import Image

from asp_gym import Assembly, InvalidAssemblyError, InvalidRobotError
from asp_gym.cli import env_demo, main, run
from asp_gym.errors import (
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OS,
    EXIT_OUTPUT,
    EXIT_RENDER,
    EXIT_USAGE,
    InputFileError,
    Interrupted,
    OutputPathError,
    RenderingUnavailableError,
)


def test_sample_prints_valid_json(capsys):
    assert main(["sample", "--num", "3", "--seed", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3
    for line in lines:
        assert json.loads(line)["schema"] == "asp_gym.assembly"
        Assembly.from_json(line)


def test_check_reports_first_placements(tmp_path, capsys):
    path = tmp_path / "a.json"
    path.write_text(t_joint_with_bracket().to_json())
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "valid first placements: [0, 2]" in out


def _one_line(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"asp-gym {command}: "), err  # one line, no traceback
    return err


def test_check_rejects_bad_file(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text('{"version": 1, "parts": [{"type": "gear", "x_mm": 500, "y_mm": 0}]}')
    assert main(["check", str(path)]) == EXIT_INPUT
    assert f"error: {path}: part 0: field 'type'" in _one_line(capsys, "check")


def test_input_files_are_named_and_bounded(tmp_path, capsys):
    # issue 10: a directory gave an IsADirectoryError traceback, a non-UTF-8 file an error without its name,
    # and a 69 MB file was parsed for 7.5 s before being refused
    cases = {"dir": (tmp_path, "is a directory"), "missing": (tmp_path / "nope.json", "no such file")}
    latin = tmp_path / "latin1.json"
    latin.write_bytes('{"schema": "asp_gym.assembly", "note": "caf\xe9"}'.encode("latin-1"))
    cases["latin1"] = (latin, "not UTF-8 text (byte 0xe9 at offset 43)")
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as fh:  # sparse: 69 MB on paper, nothing to parse
        fh.truncate(69_000_000)
    cases["huge"] = (huge, "69,000,000 bytes is larger than the 1,048,576-byte limit")
    for name, (path, message) in cases.items():
        for command in ("check", "render"):
            assert main([command, str(path)]) == EXIT_INPUT, name
            err = _one_line(capsys, command)
            assert str(path) in err and message in err, (name, err)


@pytest.mark.parametrize(("argv", "message"), [
    (["sample", "--max-parts", "30"], "max_parts=30: must be an integer in [1, 24]"),
    (["sample", "--min-parts", "5", "--max-parts", "4"], "min_parts (5) <= max_parts (4)"),
    (["sample", "--robot", "nope"], "unknown robot 'nope'"),
    (["render", "a.json", "--out", "x.png", "--width", "0"], "frame size 0x480 px"),
])
def test_bad_arguments_are_one_line(tmp_path, monkeypatch, capsys, argv, message):
    # issue 10: `sample --max-parts 30` ended in a RuntimeError traceback
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.json").write_text(t_joint_with_bracket().to_json())
    assert main(argv) == EXIT_USAGE
    assert message in _one_line(capsys, argv[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_sample_refuses_a_negative_count(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sample", "--num", "-1"])
    assert exc.value.code == EXIT_USAGE and "-1 must be >= 0" in capsys.readouterr().err


def test_render_checks_the_output_path_before_any_work(tmp_path, monkeypatch, capsys):
    # issue 10: `render --out DIR` failed after rendering (IsADirectoryError, a stray *.tmp file)
    import asp_gym.sim.render as render

    src = tmp_path / "a.json"
    src.write_text(t_joint_with_bracket().to_json())
    (tmp_path / "shot.png").mkdir()
    (tmp_path / "blocker").write_text("x")

    def unreachable(*args, **kwargs):
        raise AssertionError("rendered before checking --out")

    monkeypatch.setattr(render.SceneRenderer, "render", unreachable)
    for out, message in ((tmp_path / "shot.png", "is a directory"),
                         (tmp_path / "blocker" / "a.png", "blocker is a file, not a directory")):
        assert main(["render", str(src), "--out", str(out)]) == EXIT_OUTPUT
        assert message in _one_line(capsys, "render")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "blocker", "shot.png"]
    assert list((tmp_path / "shot.png").iterdir()) == []


def test_render_creates_missing_output_directories(tmp_path):
    src = tmp_path / "a.json"
    src.write_text(t_joint_with_bracket().to_json())
    out = tmp_path / "new" / "dir" / "a.png"
    assert main(["render", str(src), "--out", str(out), "--height", "48", "--width", "64"]) == 0
    with Image.open(out) as im:
        assert im.size == (64, 48)
    assert sorted(p.name for p in out.parent.iterdir()) == ["a.png"]  # no temporary file left


def _raiser(exc):
    def func(args):
        if isinstance(exc, Warning):
            warnings.warn(str(exc), type(exc), stacklevel=1)
            return 0
        raise exc

    return func


ERRORS = [
    (ValueError("bad --x"), EXIT_USAGE, "error: bad --x"),
    (InvalidRobotError("unknown robot 'x'"), EXIT_USAGE, "error: unknown robot 'x'"),
    (InvalidAssemblyError("a.json: part 1: overlaps part 0"), EXIT_INPUT, "error: a.json: part 1"),
    (InputFileError("a.json: is a directory"), EXIT_INPUT, "error: a.json: is a directory"),
    (OutputPathError("out: is a directory"), EXIT_OUTPUT, "error: out: is a directory"),
    (RenderingUnavailableError("set MUJOCO_GL=egl"), EXIT_RENDER, "error: set MUJOCO_GL=egl"),
    (PermissionError(13, "Permission denied", "/x"), EXIT_OS, "error: /x: Permission denied"),
    (KeyboardInterrupt(), EXIT_INTERRUPTED, "interrupted (Ctrl-C)"),
    (Interrupted("stopped; resume with X", signal.SIGTERM), 143, "interrupted: stopped; resume with X"),
    (ZeroDivisionError("division by zero"), EXIT_INTERNAL, "internal error: ZeroDivisionError: division by zero "
                                                           "(this is a bug; rerun with --debug"),
    (RuntimeError("line one\nline two"), EXIT_INTERNAL, "internal error: RuntimeError: line one line two"),
]


@pytest.mark.parametrize(("exc", "code", "line"), ERRORS, ids=[type(e[0]).__name__ for e in ERRORS])
def test_run_turns_each_error_class_into_one_line_and_its_exit_code(exc, code, line):
    err = io.StringIO()
    assert run(_parser(exc), ["job"], stderr=err) == code
    text = err.getvalue()
    assert text.count("\n") == 1 and text.startswith(f"asp-gym job: {line}"), text
    with pytest.raises(type(exc)):  # --debug: the exception (and its traceback) instead
        run(_parser(exc), ["job", "--debug"])


def _parser(exc):
    parser = argparse.ArgumentParser(prog="asp-gym")
    parser.add_subparsers(dest="command").add_parser("job").set_defaults(func=_raiser(exc))
    return parser


def test_run_shows_warnings_as_one_line(recwarn):
    err = io.StringIO()
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert run(_parser(RuntimeWarning("took over a stale lock\nof pid 1")), ["job"], stderr=err) == 0
    assert err.getvalue() == "asp-gym job: warning: took over a stale lock of pid 1\n"


def test_render_and_env_demo_write_pngs(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(t_joint_with_bracket().to_json())
    out = tmp_path / "a.png"
    assert main(["render", str(path), "--out", str(out), "--height", "96", "--width", "128"]) == 0
    assert out.stat().st_size > 1000
    summary = env_demo(tmp_path / "demo", episodes=3, seed=0)
    assert summary["episodes"] == 3
    assert (tmp_path / "demo" / "scene.png").stat().st_size > 1000


def test_render_draws_a_3d_frame_as_png_and_gif(tmp_path, capsys):
    from frames_pictures import bridge

    path = tmp_path / "frame.json"
    path.write_text(bridge().to_json())  # assembly JSON version 2 (frames3d)
    assert main(["render", str(path), "--out", str(tmp_path / "f.png"), "--placed", "--height", "96",
                 "--width", "128"]) == 0
    assert main(["render", str(path), "--out", str(tmp_path / "f.gif"), "--frames-per-part", "4", "--height", "60",
                 "--width", "80"]) == 0
    assert "order 1,2,0; 12 frames" in capsys.readouterr().out  # the FramesChecker's table and motions
    with Image.open(tmp_path / "f.png") as im:
        assert im.size == (128, 96)


@pytest.mark.parametrize("argv", [["sample", "--num", "x"], ["render"], ["check", "a.json", "--bogus"], []])
def test_usage_errors_are_one_line_with_a_hint_at_help(argv, capsys):
    # issue 19 item 11: argparse printed its usage block (up to 29 lines) before the error line
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    prog = "asp-gym" + (f" {argv[0]}" if argv else "")
    assert exc.value.code == EXIT_USAGE and err.count("\n") == 1, err
    assert err.startswith(f"{prog}: error: ") and err.endswith(f"(see '{prog} --help')\n")
