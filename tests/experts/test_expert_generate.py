"""Dataset generation (experts/generate.py): quotas, determinism, resume, argument checks, the config and
the ``generate`` command."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from read_only import cli_command, run_with_read_only

from asp_gym.cli_args import field_help
from asp_gym.errors import EXIT_OUTPUT, OutputPathError
from asp_gym.sim.robot import RobotSpec, get_robot
from experts import DatasetError, GenerationConfig, generate_dataset, load_dataset
from experts.cli import generation_config_from_args, register
from experts.cli import main as cli_main
from experts.errors import EXIT_DATASET

ROOT = Path(__file__).resolve().parents[2]


def files_of(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir()) if p.is_file()}


def test_resume_after_stopping_equals_uninterrupted_run(reference, small_config, tmp_path):
    path = tmp_path / "part"
    first = generate_dataset(path, 28, small_config, max_new_shards=2, progress=False)
    assert not first.complete and first.shards_done == 2
    with pytest.raises(DatasetError, match="incomplete"):
        load_dataset(path)
    assert len(load_dataset(path, allow_incomplete=True)) == 16
    second = generate_dataset(path, 28, small_config, resume=True, progress=False)
    assert second.complete and second.shards_generated == 2
    assert files_of(path) == files_of(reference)


def test_resume_after_losing_trailing_shards(reference, small_config, tmp_path):
    # what a kill leaves: a finished shard file the manifest never recorded, a missing shard, a temp file
    path = tmp_path / "killed"
    shutil.copytree(reference, path)
    m = json.loads((path / "manifest.json").read_text())
    m["shards"] = [s for s in m["shards"] if s["index"] < 2]
    m["complete"] = False
    (path / "manifest.json").write_text(json.dumps(m))
    (path / "shard-00003.jsonl.gz").unlink()
    (path / ".shard-00003.jsonl.gz.tmp-123").write_bytes(b"partial")
    res = generate_dataset(path, 28, small_config, resume=True, progress=False)
    assert res.complete and res.shards_generated == 2
    assert files_of(path) == files_of(reference)


def test_resume_removes_the_temporary_files_of_the_shared_atomic_write(reference, small_config, tmp_path):
    # issue 18: shards are written by asp_gym.files.atomic_write, whose temporary files are .<name>.<random>.tmp
    from asp_gym.files import atomic_path

    path = tmp_path / "killed-atomic"
    shutil.copytree(reference, path)
    m = json.loads((path / "manifest.json").read_text())
    m["shards"], m["complete"] = m["shards"][:3], False
    (path / "manifest.json").write_text(json.dumps(m))
    (path / "shard-00003.jsonl.gz").unlink()
    with pytest.raises(KeyboardInterrupt), atomic_path(path / "unused") as tmp:  # how atomic_write names it
        leftover = tmp.with_name(tmp.name.replace(".unused.", ".shard-00003.jsonl.gz."))
        leftover.write_bytes(b"partial")
        raise KeyboardInterrupt  # atomic_path removes its own file; the copy stays, as after a kill
    assert leftover.name.startswith(".shard-00003.jsonl.gz.") and leftover.exists()
    assert generate_dataset(path, 28, small_config, resume=True, progress=False).shards_generated == 1
    assert files_of(path) == files_of(reference) and not leftover.exists()


def test_worker_count_does_not_change_the_data(reference, small_config, tmp_path):
    path = tmp_path / "two"
    generate_dataset(path, 28, dataclasses.replace(small_config, workers=2), progress=False)
    assert files_of(path) == files_of(reference)


def test_keyword_changes_equal_the_config(reference, tmp_path):
    # any GenerationConfig field is a keyword change of the config (asp_gym.with_changes), infeasible_fraction too
    path = tmp_path / "kw"
    generate_dataset(path, 28, GenerationConfig(infeasible_fraction=0.5), seed=7, workers=1, shard_size=8,
                     min_parts=3, max_parts=6, infeasible_fraction=0.25, progress=False)
    assert files_of(path) == files_of(reference)
    no_config = tmp_path / "no_config"
    generate_dataset(no_config, 28, seed=7, workers=1, shard_size=8, max_parts=6, infeasible_fraction=0.25,
                     progress=False)
    assert files_of(no_config) == files_of(reference)


def test_an_unknown_change_is_refused_in_one_line_before_writing(tmp_path):
    with pytest.raises(ValueError, match=r"^generate_dataset: unknown option 'infeasible_fractoin' \(did you mean "
                                         r"'infeasible_fraction'\?\); the options are the fields of "
                                         r"GenerationConfig: infeasible_fraction, min_parts, "):
        generate_dataset(tmp_path / "out", 4, infeasible_fractoin=0.2, progress=False)
    with pytest.raises(ValueError, match=r"GenerationConfig.seed=None: must be an integer >= 0"):
        generate_dataset(tmp_path / "out", 4, seed=None, progress=False)  # a change is a value, not "not given"
    assert list(tmp_path.iterdir()) == []


def test_killed_cli_run_resumes_to_the_same_bytes(reference, tmp_path):
    path = tmp_path / "sigkill"
    argv = [sys.executable, "-m", "experts.cli", "generate", str(path), "--num", "28", "--infeasible-fraction",
            "0.25", "--min-parts", "3", "--max-parts", "6", "--seed", "7", "--shard-size", "8", "--workers", "1",
            "--no-progress"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            mpath = path / "manifest.json"
            if mpath.exists() and json.loads(mpath.read_text())["shards"]:
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    m = json.loads((path / "manifest.json").read_text())
    assert 1 <= len(m["shards"]) < 4 and not m["complete"]
    assert subprocess.run(argv + ["--resume"], cwd=ROOT, env=env, capture_output=True).returncode == 0
    assert files_of(path) == files_of(reference)


def test_resume_with_different_arguments_is_refused(reference, small_config, tmp_path):
    path = tmp_path / "other"
    shutil.copytree(reference, path)
    before = files_of(path)
    with pytest.raises(DatasetError, match=r"cannot resume with different arguments \(seed: on disk 7, now 8"):
        generate_dataset(path, 28, small_config, seed=8, resume=True, progress=False)
    with pytest.raises(DatasetError, match="already exists"):
        generate_dataset(path, 28, small_config, progress=False)
    assert files_of(path) == before


def test_too_rare_class_gives_a_clear_error(tmp_path):
    cfg = GenerationConfig(infeasible_fraction=1.0, min_parts=3, max_parts=3, workers=1, max_draws_per_record=1)
    with pytest.raises(DatasetError, match="out of reach"):
        generate_dataset(tmp_path / "rare", 4, cfg, progress=False)


def test_natural_mix_without_rebalancing(tmp_path):
    res = generate_dataset(tmp_path / "nat", 6, GenerationConfig(infeasible_fraction=None, max_parts=5, workers=1),
                           progress=False)
    m = load_dataset(tmp_path / "nat").manifest
    assert m["requested"]["num_infeasible"] is None
    assert res.draws == 6  # every draw kept


# ---------------------------------------------------------------------------- argument checks
def test_config_checks_its_fields():
    with pytest.raises(ValueError, match="infeasible_fraction"):
        GenerationConfig(infeasible_fraction=1.5)
    with pytest.raises(ValueError, match=r"size_weights=\(1, 2\): needs 5 non-negative weights"):
        GenerationConfig(size_weights=[1, 2])
    with pytest.raises(ValueError, match="max_draws_per_record"):
        GenerationConfig(max_draws_per_record=0)
    with pytest.raises(ValueError, match="generator_params: robot"):
        GenerationConfig(generator_params={"robot": "iiwa14"})
    with pytest.raises(ValueError, match="generator_params: .*mode"):
        GenerationConfig(generator_params={"mode": "magic"})
    with pytest.raises(ValueError, match="generator_params: .*unexpected keyword"):
        GenerationConfig(generator_params={"colour": "red"})
    cfg = GenerationConfig(size_weights=[1, 1, 1, 1, 2])
    assert cfg.size_weights == (1.0, 1.0, 1.0, 1.0, 2.0)
    assert hash(cfg) == hash(GenerationConfig(size_weights=cfg.size_weights))


BAD = [
    (dict(workers=0), "workers=0"),
    (dict(max_parts=30), r"max_parts=30: above asp_gym.MAX_ASSEMBLY_PARTS=24"),
    (dict(min_parts=5, max_parts=4), r"min_parts=5 > max_parts=4"),
    (dict(robot="nope"), r"unknown robot 'nope'; known robots: .*iiwa7"),
    (dict(seed=-1), "seed=-1"),
    (dict(shard_size=0), "shard_size=0"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD, ids=[next(iter(k)) + "-" + str(next(iter(k.values())))
                                                        for k, _ in BAD])
def test_bad_arguments_raise_before_anything_is_written(tmp_path, kwargs, match):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=match):  # as keyword overrides of generate_dataset ...
        generate_dataset(out, 20, **kwargs, progress=False)
    assert not out.exists()
    with pytest.raises(ValueError, match=match):  # ... and as GenerationConfig fields
        generate_dataset(out, 20, GenerationConfig(**kwargs), progress=False)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_count_path_and_robot_spec_raise_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="num_assemblies=0"):
        generate_dataset(tmp_path / "zero", 0, progress=False)
    with pytest.raises(ValueError, match="max_new_shards=-1"):
        generate_dataset(tmp_path / "neg", 4, max_new_shards=-1, progress=False)
    with pytest.raises(ValueError, match="config="):
        generate_dataset(tmp_path / "cfg", 4, {"seed": 1}, progress=False)
    with pytest.raises(ValueError, match=r"a RobotSpec must be a registered robot"):
        generate_dataset(tmp_path / "custom", 4, robot=RobotSpec(name="custom", mjcf="kuka_iiwa7/iiwa7.xml"),
                         progress=False)
    with pytest.raises(ValueError, match="size_weights has 5 weights"):
        generate_dataset(tmp_path / "w", 4, GenerationConfig(size_weights=(1, 1, 1, 1, 1)), max_parts=4,
                         progress=False)
    assert list(tmp_path.iterdir()) == []
    afile = tmp_path / "a_file"
    afile.write_text("not a dataset")
    with pytest.raises(OutputPathError, match=r"a_file: is a file; the dataset directory must be a directory"):
        generate_dataset(afile, 4, progress=False)
    with pytest.raises(OutputPathError, match=r"a_file is a file, not a directory"):
        generate_dataset(afile / "inside", 4, progress=False)
    assert list(tmp_path.iterdir()) == [afile] and afile.read_text() == "not a dataset"


def test_robot_spec_with_moved_base(tmp_path):
    spec = get_robot("iiwa7").with_base((0.05, -0.1, 0.0), 10.0)
    generate_dataset(tmp_path / "moved", 3, GenerationConfig(max_parts=3, workers=1), robot=spec, progress=False)
    ds = load_dataset(tmp_path / "moved")
    assert ds.manifest["params"]["robot"] == "iiwa7"
    assert ds.manifest["params"]["robot_spec"]["base_pos_m"] == [0.05, -0.1, 0.0]
    assert ds.robot == spec


# ---------------------------------------------------------------------------- the generate command
def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="asp-gym")
    register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def _flags(cfg: GenerationConfig) -> list[str]:
    """The command-line flags that spell every (flag-able) field of ``cfg``."""
    out = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if f.name == "generator_params":
            continue
        flag = "--" + f.name.replace("_", "-")
        out += [flag] + ([str(v) for v in value] if isinstance(value, tuple) else [str(value)])
    return out


def test_config_round_trips_through_the_cli_flags():
    cfg = GenerationConfig(infeasible_fraction=0.3, min_parts=4, max_parts=6, size_weights=(1.0, 2.5, 3.0),
                           robot="iiwa7_offset", seed=9, workers=2, shard_size=17, max_draws_per_record=40)
    args = _parse(["generate", "out", "--num", "50", *_flags(cfg), "--max-new-shards", "2", "--no-progress"])
    assert generation_config_from_args(args) == cfg
    assert (args.num, args.max_new_shards, args.progress, args.resume) == (50, 2, False, False)
    assert generation_config_from_args(_parse(["generate", "out"])) == GenerationConfig()
    none = _parse(["generate", "out", "--infeasible-fraction", "none", "--workers", "none"])
    assert generation_config_from_args(none) == GenerationConfig(infeasible_fraction=None, workers=None)
    # the older spellings: comma-separated weights, a negative fraction for the natural mix
    old = _parse(["generate", "out", "--size-weights", "1,2.5,3", "--min-parts", "4", "--max-parts", "6",
                  "--infeasible-fraction", "-1"])
    assert generation_config_from_args(old) == GenerationConfig(size_weights=(1.0, 2.5, 3.0), min_parts=4,
                                                                max_parts=6, infeasible_fraction=None)


def test_every_config_field_is_documented_once():
    names = [f.name for f in dataclasses.fields(GenerationConfig)]
    helps = field_help(GenerationConfig)
    assert sorted(helps) == sorted(names) and all(helps.values())
    assert all(GenerationConfig.__doc__.count(f":param {n}:") == 1 for n in names)


@pytest.mark.parametrize(("flags", "match"), [
    (["--workers", "0"], "workers=0"),
    (["--max-parts", "30"], "max_parts=30"),
    (["--min-parts", "5", "--max-parts", "4"], "min_parts=5 > max_parts=4"),
    (["--robot", "nope"], "unknown robot 'nope'"),
    (["--num", "0"], "num_assemblies=0"),
])
def test_cli_user_errors_are_one_line(tmp_path, capsys, flags, match):
    out = tmp_path / "out"
    assert cli_main(["generate", str(out), "--no-progress", *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith("asp-gym generate: error: ") and err.count("\n") == 1 and match in err
    assert "Traceback" not in err and not out.exists()


def test_cli_generate_into_a_read_only_folder_is_an_output_error(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    for target in (folder / "d", folder):
        res = run_with_read_only(folder, cli_command("experts.cli", "generate", str(target), "--num", "4",
                                                     "--workers", "1", "--no-progress"))
        assert res.returncode == EXIT_OUTPUT, res.stderr
        assert res.stderr.startswith("asp-gym generate: error: ") and res.stderr.count("\n") == 1
        assert "not writable" in res.stderr and str(folder) in res.stderr
    assert list(folder.iterdir()) == []


def test_cli_generate_under_a_file_is_an_output_error(tmp_path, capsys):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("x")
    for target in (blocker, blocker / "d"):
        assert cli_main(["generate", str(target), "--num", "4", "--workers", "1", "--no-progress"]) == EXIT_OUTPUT
        err = capsys.readouterr().err
        assert err.startswith("asp-gym generate: error: ") and err.count("\n") == 1 and "is a file" in err
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("argv", [["generate"], ["generate", "d", "--num", "x"], ["dataset-stats", "d", "--nope"]])
def test_cli_usage_errors_are_one_line_with_a_hint_at_help(argv, capsys):
    # issue 19 item 11: argparse printed its usage block before the error line
    with pytest.raises(SystemExit) as exc:
        cli_main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"asp-gym {argv[0]}: error: ") and err.endswith(f"(see 'asp-gym {argv[0]} --help')\n")


def test_cli_generate_reports_and_refuses_an_existing_dataset(tmp_path, capsys):
    path = tmp_path / "cli"
    rc = cli_main(["generate", str(path), "--num", "12", "--infeasible-fraction", "0.25", "--max-parts", "6",
                   "--seed", "3", "--workers", "1", "--shard-size", "6", "--no-progress"])
    assert rc == 0
    assert "12 assemblies (9 feasible, 3 infeasible" in capsys.readouterr().out
    assert cli_main(["generate", str(path), "--num", "12", "--workers", "1", "--no-progress"]) == EXIT_DATASET
    err = capsys.readouterr().err
    assert err.startswith("asp-gym generate: error: ") and "already exists" in err


def test_unguarded_script_generates_in_process_instead_of_hanging(tmp_path):
    # spawn workers re-import __main__: a script without an `if __name__ == "__main__":` guard would make
    # every worker start its own generation; the library falls back to one process and says why
    import subprocess
    import sys

    script = tmp_path / "make_data.py"
    target = str(tmp_path / "ds")
    script.write_text(f"import experts\nexperts.generate_dataset({target!r}, 40, workers=2, shard_size=10, "
                      "progress=False)\n")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "has no 'if __name__ == \"__main__\":' guard" in proc.stderr
    import experts

    assert len(experts.load_dataset(tmp_path / "ds")) == 40
