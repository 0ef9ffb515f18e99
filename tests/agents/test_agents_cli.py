"""The asp-gym command: agents subcommands (train, plan, evaluate, demo) and the other layers' registration."""

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from helpers import t_joint_with_bracket

import agents
import agents.train
import asp_gym.cli as asp_gym_cli
import experts
from agents import cli
from agents.demo import DemoConfig, run_demo
from agents.errors import EXIT_CHECKPOINT
from asp_gym import InvalidAssemblyError
from asp_gym.errors import EXIT_INPUT, EXIT_OUTPUT, EXIT_USAGE
from experts.errors import EXIT_DATASET

ROOT = Path(__file__).resolve().parents[2]

TINY_TRAIN = ["--epochs", "1", "--validity-epochs", "1", "--validity-min-steps", "20", "--no-progress",
              "--hidden-channels", "16", "--validity-hidden", "16", "--validity-layers", "1"]


def test_parser_has_every_layer():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = set(sub.choices)
    assert {"train", "plan", "evaluate", "demo"} <= names
    assert {"generate", "dataset-stats"} <= names  # experts.cli
    assert {"sample", "render", "env-demo"} <= names  # asp_gym.cli


def _one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert err.endswith("\n") and err.count("\n") == 1, err  # one line, no traceback
    assert err.startswith(f"asp-gym {command}: error: ")
    return err


@pytest.mark.parametrize("kind", ["directory", "under_a_file"])
def test_train_refuses_a_bad_out_path_before_any_work(tiny_dataset_dir, tmp_path, monkeypatch, capsys, kind):
    def unreachable(*args, **kwargs):
        raise AssertionError("train did work before checking --out")

    monkeypatch.setattr(agents.train, "train_bc", unreachable)
    monkeypatch.setattr(experts, "load_dataset", unreachable)
    if kind == "directory":
        out = tmp_path / "runs"
        out.mkdir()
        target, expected = out, "is a directory"
    else:
        out = tmp_path / "notes.txt"
        out.write_text("x")
        target, expected = out / "model.pt", "is a file"
    assert cli.main(["train", str(tiny_dataset_dir), "--out", str(target), *TINY_TRAIN]) == EXIT_OUTPUT
    assert expected in _one_line_error(capsys, "train")
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # nothing written (no .tmp either)
    if out.is_dir():
        assert list(out.iterdir()) == []


def _files(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("out", ["d/shard-00000.jsonl.gz", "d/manifest.json", "d/sub/model.pt", "alias/model.pt"])
def test_train_refuses_an_out_inside_its_dataset(tiny_dataset_dir, tmp_path, monkeypatch, capsys, out):
    data = shutil.copytree(tiny_dataset_dir, tmp_path / "d")
    (tmp_path / "alias").symlink_to(data)
    before = _files(data)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["train", "d", "--out", out, *TINY_TRAIN]) == EXIT_OUTPUT
    err = _one_line_error(capsys, "train")
    assert "inside the input directory d" in err and "write it to a path outside d" in err
    assert _files(data) == before and len(experts.load_dataset(data)) == 60  # the dataset still loads


def test_train_refuses_an_out_ending_in_a_slash(tiny_dataset_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["train", str(tiny_dataset_dir), "--out", "newdir/", *TINY_TRAIN]) == EXIT_OUTPUT
    assert "newdir/: ends in '/', so it names a directory" in _one_line_error(capsys, "train")
    assert list(tmp_path.iterdir()) == []  # no file named newdir


def test_train_plan_evaluate(offset_dataset_dir, tiny_dataset_dir, tmp_path, capsys):
    ckpt = tmp_path / "m.pt"
    assert cli.main(["train", str(offset_dataset_dir), "--out", str(ckpt), *TINY_TRAIN,
                     "--max-sequences", "50"]) == 0
    out = capsys.readouterr().out
    assert "fitted the validity model" in out and "'iiwa7_offset'" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pt"]
    meta = torch.load(ckpt, weights_only=True)["meta"]
    assert meta["robot"]["name"] == "iiwa7_offset" and meta["robot"]["base_pos_m"] == [-0.15, 0.30, 0.0]
    assert (meta["search"]["head"], meta["search"]["threshold"], meta["search"]["max_sequences"]) == \
        ("validity", 0.5, 50)
    assert meta["dataset"] == str(offset_dataset_dir) and "validity_model" in meta
    pol = agents.BCPolicy.load(ckpt)
    assert pol.config.hidden_channels == 16 and pol.config.relation_layers == 3  # relational, narrowed
    assert pol.validity.config.hidden == 16 and pol.robot.name == "iiwa7_offset"

    rec = next(r for r in experts.load_dataset(offset_dataset_dir) if r.feasible and r.num_parts >= 4)
    asm = tmp_path / "a.json"
    asm.write_text(rec.assembly.to_json())
    capsys.readouterr()
    assert cli.main(["plan", str(ckpt), str(asm), "--json", "--replay", "--threshold", "0.0"]) == 0
    planned = json.loads(capsys.readouterr().out)
    assert (planned["num_parts"], planned["head"], planned["threshold"]) == (rec.num_parts, "validity", 0.0)
    assert planned["sequences"]
    top = tuple(planned["sequences"][0]["sequence"])
    # replayed in an env of the checkpoint's robot: the outcome the record's table predicts
    assert planned["replay"]["success"] == rec.solution.table.is_valid_sequence(top)
    assert cli.main(["plan", str(ckpt), str(asm), "--json", "--head", "network", "--threshold", "0.3"]) == 0
    overridden = json.loads(capsys.readouterr().out)
    assert (overridden["head"], overridden["threshold"]) == ("network", 0.3)
    expected = pol.plan(rec.assembly, head="network", threshold=0.3)
    assert overridden["num_sequences"] == len(expected)

    assert cli.main(["evaluate", str(ckpt), "--episodes", "2", "--max-parts", "5"]) == 0
    assert capsys.readouterr().out.startswith("2 episodes")
    assert cli.main(["evaluate", str(ckpt), "--dataset", str(offset_dataset_dir), "--max-assemblies", "3"]) == 0
    assert "seq AUC" in capsys.readouterr().out
    # a dataset of another robot is refused with one line naming both robots
    assert cli.main(["evaluate", str(ckpt), "--dataset", str(tiny_dataset_dir), "--max-assemblies", "3"]) == 2
    err = _one_line_error(capsys, "evaluate")
    assert "'iiwa7_offset'" in err and "'iiwa7'" in err


def test_errors_are_reported(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    asm = tmp_path / "a.json"
    asm.write_text(t_joint_with_bracket().to_json())
    assert cli.main(["plan", str(bad), str(asm)]) == EXIT_CHECKPOINT
    assert "bad.pt" in _one_line_error(capsys, "plan")
    assert cli.main(["plan", str(tmp_path / "missing.pt"), str(asm)]) == EXIT_CHECKPOINT
    assert "missing.pt" in _one_line_error(capsys, "plan")
    assert cli.main(["plan", str(tmp_path), str(asm)]) == EXIT_CHECKPOINT
    assert "is a directory" in _one_line_error(capsys, "plan")
    asm.write_text("{}")  # the assembly file is checked before the checkpoint is read
    assert cli.main(["plan", str(bad), str(asm)]) == EXIT_INPUT
    assert "a.json" in _one_line_error(capsys, "plan")
    assert cli.main([]) == 0
    capsys.readouterr()


def _forbid(monkeypatch, *targets):
    def unreachable(*args, **kwargs):
        raise AssertionError("expensive work started before the arguments were checked")

    for obj, name in targets:
        monkeypatch.setattr(obj, name, unreachable)


@pytest.mark.parametrize(("flags", "match"), [
    (["--threshold", "5"], "threshold=5.0: must be a finite number in [0, 1]"),
    (["--threshold", "nan"], "threshold=nan: must be a finite number in [0, 1]"),
    (["--max-sequences", "0"], "max_sequences=0"),
])
def test_plan_checks_planner_flags_before_loading(tmp_path, monkeypatch, capsys, flags, match):
    # issue 10: `plan --threshold 5` / `nan` were accepted
    _forbid(monkeypatch, (agents.BCPolicy, "load"))
    asm = tmp_path / "a.json"
    asm.write_text(t_joint_with_bracket().to_json())
    assert cli.main(["plan", str(tmp_path / "m.pt"), str(asm), *flags]) == EXIT_USAGE
    assert match in _one_line_error(capsys, "plan")


def test_plan_top_must_not_be_negative(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's usage error
        cli.main(["plan", "m.pt", "a.json", "--top", "-1"])
    assert exc.value.code == EXIT_USAGE and "--top: -1 must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize(("flags", "match"), [
    (["--batch-size", "0"], "batch_size=0: must be an integer >= 1"),
    (["--val-fraction", "1"], "val_fraction=1.0: must be a finite number in [0, 1)"),
])
def test_train_checks_its_config_before_loading(tiny_dataset_dir, tmp_path, monkeypatch, capsys, flags, match):
    # issue 10: `train --batch-size 0` and `--val-fraction 1` were accepted
    _forbid(monkeypatch, (experts, "load_dataset"), (agents.train, "train_bc"))
    assert cli.main(["train", str(tiny_dataset_dir), "--out", str(tmp_path / "m.pt"), *flags]) == EXIT_USAGE
    assert match in _one_line_error(capsys, "train")
    assert list(tmp_path.iterdir()) == []


def test_train_and_evaluate_name_a_missing_dataset(tmp_path, capsys):
    afile = tmp_path / "a.json"
    afile.write_text("{}")
    assert cli.main(["train", str(afile), "--out", str(tmp_path / "m.pt")]) == EXIT_DATASET
    assert "not a dataset directory" in _one_line_error(capsys, "train")
    assert cli.main(["evaluate", str(tmp_path / "m.pt"), "--dataset", str(tmp_path)]) == EXIT_DATASET
    assert "manifest.json: not found" in _one_line_error(capsys, "evaluate")


def test_every_subcommand_gets_debug_and_one_line_errors(monkeypatch, capsys):
    # subcommands other layers register in build_parser go through the same handler
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    asp_gym_cli.add_debug_flag(parser)
    assert all(any("--debug" in a.option_strings for a in p._actions) for p in sub.choices.values())

    def boom(args):
        raise InvalidAssemblyError("part 2: field 'type': bad")

    build = cli.build_parser

    def patched():
        p = build()
        s = next(a for a in p._actions if a.dest == "command")
        s.choices["plan"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(cli, "build_parser", patched)
    assert cli.main(["plan", "m.pt", "a.json"]) == EXIT_INPUT
    assert _one_line_error(capsys, "plan").endswith("error: part 2: field 'type': bad\n")
    with pytest.raises(InvalidAssemblyError):
        cli.main(["plan", "m.pt", "a.json", "--debug"])
    with pytest.raises(InvalidAssemblyError):
        cli.main(["--debug", "plan", "m.pt", "a.json"])


def test_demo_runs_end_to_end_on_a_tiny_budget(tmp_path, capsys):
    stream = io.StringIO()
    out = tmp_path / "demo"
    tiny_validity = agents.ValidityModelConfig(hidden=16, layers=1, epochs=1, min_steps=20)
    config = DemoConfig(out=str(out), num_assemblies=40, epochs=1, test_fraction=0.25)
    summary = run_demo(config, train=agents.TrainConfig(progress=False), validity=tiny_validity, stream=stream)
    text = stream.getvalue()
    # issue 18: the demo printed one line and then stayed silent; now every phase has a bar on stderr
    bars = capsys.readouterr().err
    for phase in ("generate data_40_s0", "build_samples", "train_bc", "validity features", "fit_validity_model",
                  "evaluate:", "evaluate episodes", "render gif"):
        assert phase in bars, phase
    assert "[demo] dataset: 40 assemblies" in text and "learned validity model" in text
    assert summary["variant"] == "relational" and summary["head"] == "validity"
    assert (out / "model.pt").exists() and (out / "demo.json").exists()
    assert json.loads((out / "demo.json").read_text())["checkpoint"] == str(out / "model.pt")
    held_out = sum(d["num_assemblies"] for d in summary["report"]["by_size"].values())
    assert held_out >= 8 and summary["episodes"]["episodes"] == held_out
    weighted = sum(d["replay_success"] * d["num_assemblies"] for d in summary["report"]["by_size"].values())
    assert summary["report"]["replay_success"] == pytest.approx(weighted / held_out)
    assert summary["network_report"]["by_size"].keys() == summary["report"]["by_size"].keys()
    assert summary["gif"] == str(out / "planned_sequence.gif")
    assert (out / "planned_sequence.gif").read_bytes()[:4] == b"GIF8"
    # a second run reuses the generated dataset
    again = run_demo(DemoConfig(out=str(out), num_assemblies=40, epochs=1, test_fraction=0.25, gif=False,
                                progress=False), train=agents.TrainConfig(), validity=tiny_validity,
                     stream=io.StringIO())
    assert again["dataset"] == summary["dataset"] and again["gif"] is None
    assert capsys.readouterr().err == ""  # progress=False: silent


# the `asp-gym` console script (pyproject: agents.cli:main) and the module form
_ENTRY_POINTS = {"script": ["-c", "import sys; from agents.cli import main; sys.exit(main())"],
                 "module": ["-m", "agents.cli"]}


def _wait_until_mapped(pid: int, library: str, timeout: float = 120.0) -> None:
    """Wait until process ``pid`` has loaded a shared library whose path contains ``library`` (Linux)."""
    deadline = time.monotonic() + timeout
    while library not in Path(f"/proc/{pid}/maps").read_text():
        assert time.monotonic() < deadline, f"{library} never loaded"
        time.sleep(0.01)


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="reads /proc/PID/maps (Linux)")
@pytest.mark.parametrize(("library", "delay"), [("_multiarray_umath", 0.0), ("libtorch_cpu", 0.3)])
@pytest.mark.parametrize("entry", sorted(_ENTRY_POINTS))
def test_ctrl_c_while_the_command_starts_is_one_line_and_130(entry, library, delay):
    # issue 19 item 7: a SIGINT during the imports (NumPy, PyTorch, PyG, MuJoCo: seconds) printed a 50-line
    # traceback. The signal is sent once the child is inside the import of NumPy, or of PyTorch.
    argv = [sys.executable, *_ENTRY_POINTS[entry], "sample", "--num", "100000000"]  # runs long once started
    proc = subprocess.Popen(argv, cwd=ROOT, env=dict(os.environ, MUJOCO_GL="egl"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_until_mapped(proc.pid, library)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and len(err.splitlines()) <= 2, err[-2000:]
    assert "interrupted (Ctrl-C)" in err


@pytest.mark.parametrize(("argv", "prog"), [
    (["train"], "asp-gym train"),                                     # a missing positional
    (["plan", "m.pt", "a.json", "--top", "x"], "asp-gym plan"),       # a bad value
    (["rl", "train", "d", "--no-such-flag"], "asp-gym rl train"),     # an unknown flag, two levels down
    (["feasibility"], "asp-gym feasibility"),                         # a missing action
    (["no-such-command"], "asp-gym"),                                 # the top-level parser
])
def test_usage_errors_are_one_line_with_a_hint_at_help(argv, prog, capsys):
    # issue 19 item 11: argparse printed 12-29 lines of usage before its error line
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == EXIT_USAGE and err.count("\n") == 1, err
    assert err.startswith(f"{prog}: error: ") and err.endswith(f"(see '{prog} --help')\n")


def test_train_help_shows_every_training_option(capsys):
    # a '%' in a TrainConfig docstring once broke argparse's help (it formats help strings with %)
    with pytest.raises(SystemExit) as exc:
        cli.main(["train", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "--lr-schedule {constant,one_cycle}" in out and "--validity-min-steps" in out
