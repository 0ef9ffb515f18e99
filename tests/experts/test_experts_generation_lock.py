"""Dataset generation under interruption (experts/generation_lock.py, experts/generation_signals.py): one
run per directory, stale and foreign locks, SIGTERM and Ctrl-C keep finished shards and print how to resume."""

from __future__ import annotations

import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from experts import GenerationConfig, generate_dataset, load_dataset
from experts.cli import main as cli_main
from experts.errors import EXIT_BUSY, DatasetLockedError
from experts.generate import LOCK_FILE, GenerationInterrupted

ROOT = Path(__file__).resolve().parents[2]


def files_of(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir()) if p.is_file()}


def _wait_for(pred, timeout: float = 120.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def _lock_owner(path: Path) -> dict:
    try:
        text = (path / LOCK_FILE).read_text()
        return json.loads(text) if text.strip() else {}
    except (OSError, ValueError):
        return {}


def test_concurrent_runs_into_one_directory_are_refused(reference, small_config, tmp_path):
    # issue 3: two runs into one directory (other seed; or same parameters with resume) both did all the work
    # and reported complete=True, leaving shards of one seed under the other's manifest
    path = tmp_path / "shared"
    first: dict = {}
    t = threading.Thread(target=lambda: first.update(res=generate_dataset(path, 28, small_config, progress=False)))
    t.start()
    try:
        _wait_for(lambda: _lock_owner(path).get("pid") == os.getpid() or "res" in first, what="the first run's lock")
        assert "res" not in first, "the first run finished before the second started; make it longer"
        for kwargs in ({"seed": 1}, {"resume": True}):
            with pytest.raises(DatasetLockedError, match=rf"{path}: another generation is writing this dataset "
                                                          rf"\(pid {os.getpid()} on host '{socket.gethostname()}'"):
                generate_dataset(path, 28, small_config, progress=False, **kwargs)
    finally:
        t.join()
    assert first["res"].complete and first["res"].shards_generated == 4
    assert files_of(path) == files_of(reference)  # the lock file is gone; nothing of the refused runs


def test_a_stale_lock_is_named_and_taken_over(reference, small_config, tmp_path):
    path = tmp_path / "stale"
    path.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()  # a pid that no longer runs
    owner = {"pid": dead.pid, "host": socket.gethostname(), "started": "2026-01-01 00:00:00 UTC",
             "command": "asp-gym generate stale"}
    (path / LOCK_FILE).write_text(json.dumps(owner))
    with pytest.warns(RuntimeWarning, match=rf"took over a stale lock of pid {dead.pid} on host .* since 2026-01-01 "
                                            r"00:00:00 UTC, running 'asp-gym generate stale'"):
        res = generate_dataset(path, 28, small_config, progress=False)
    assert res.complete and files_of(path) == files_of(reference)


def test_a_lock_from_another_host_is_not_taken_over(small_config, tmp_path):
    path = tmp_path / "remote"
    path.mkdir()
    (path / LOCK_FILE).write_text(json.dumps({"pid": 4242, "host": "elsewhere.example"}))
    with pytest.raises(DatasetLockedError, match=r"pid 4242 on host 'elsewhere.example'.*written on another host.*"
                                                 r"remove .*\.generate\.lock and rerun"):
        generate_dataset(path, 28, small_config, progress=False)
    assert sorted(p.name for p in path.iterdir()) == [LOCK_FILE]


def test_sigterm_keeps_finished_shards_and_says_how_to_resume(reference, small_config, tmp_path, monkeypatch):
    # issue 5: after SIGTERM the run was gone without a word (and its workers kept writing)
    import experts.generate as gen

    real, calls = gen._make_shard, []

    def make_shard(task):
        calls.append(task.index)
        if len(calls) == 3:  # two shards finished and listed; the third is cut short
            os.kill(os.getpid(), signal.SIGTERM)
        return real(task)

    monkeypatch.setattr(gen, "_make_shard", make_shard)
    path = tmp_path / "term"
    before = signal.getsignal(signal.SIGTERM)  # SIG_DFL, or Ray's own when this worker started a Ray session
    with pytest.raises(GenerationInterrupted, match=rf"generation of {path} stopped by SIGTERM: 2 of 4 shards \(16 "
                                                    r"assemblies\) are finished and kept; continue with") as exc:
        generate_dataset(path, 28, small_config, progress=False)
    assert exc.value.exit_code == 128 + signal.SIGTERM and exc.value.result.shards_done == 2
    assert signal.getsignal(signal.SIGTERM) == before  # the previous handler is restored
    assert sorted(files_of(path)) == ["manifest.json", "shard-00000.jsonl.gz", "shard-00001.jsonl.gz"]
    assert len(load_dataset(path, allow_incomplete=True)) == 16
    monkeypatch.setattr(gen, "_make_shard", real)
    assert generate_dataset(path, 28, small_config, resume=True, progress=False).shards_generated == 2
    assert files_of(path) == files_of(reference)


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_in_one_line_and_the_printed_command_resumes(reference, tmp_path):
    # issue 5: Ctrl-C gave a KeyboardInterrupt traceback (one per worker too)
    path = tmp_path / "ctrl-c"
    argv = [sys.executable, "-m", "experts.cli", "generate", str(path), "--num", "28", "--infeasible-fraction",
            "0.25", "--min-parts", "3", "--max-parts", "6", "--seed", "7", "--shard-size", "8", "--workers", "2",
            "--no-progress"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group, as a terminal's job
    try:
        def listed() -> int:
            try:
                return len(json.loads((path / "manifest.json").read_text())["shards"])
            except (OSError, ValueError, KeyError):
                return 0

        _wait_for(lambda: listed() >= 1 or proc.poll() is not None, what="a first shard")
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the parent and its workers get SIGINT
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("asp-gym generate: interrupted: stopped by a signal: "), err
    kept = json.loads((path / "manifest.json").read_text())["shards"]
    assert 1 <= len(kept) < 4 and f"are finished and kept in {path}" in lines[0]
    before = {p.name: p.stat().st_mtime_ns for p in path.iterdir()}
    time.sleep(1.0)  # stopped workers write nothing more
    assert {p.name: p.stat().st_mtime_ns for p in path.iterdir()} == before and LOCK_FILE not in before
    command = shlex.split(lines[0].split("continue with: ", 1)[1])
    assert command[:3] == ["asp-gym", "generate", str(path)] and command[-1] == "--resume"
    assert cli_main([*command[1:], "--workers", "1"]) == 0  # the printed command (one worker: the same bytes)
    assert files_of(path) == files_of(reference)


def test_cli_reports_a_busy_directory_in_one_line(tmp_path, capsys):
    from experts.generation_lock import DirectoryLock as _DirectoryLock

    path = tmp_path / "busy"
    path.mkdir()
    with _DirectoryLock(path):
        assert cli_main(["generate", str(path), "--num", "4", "--workers", "1", "--no-progress"]) == EXIT_BUSY
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"asp-gym generate: error: {path}: another generation is writing "
                                                   f"this dataset (pid {os.getpid()} on host")
    assert list(path.iterdir()) == []  # the lock is released with its file; nothing else was written


def test_resume_command_spells_the_config():
    from experts.cli import resume_command

    cfg = GenerationConfig(infeasible_fraction=None, max_parts=6, size_weights=(1.0, 2.5, 1.0, 1.0), seed=7)
    assert resume_command("runs/d x", 28, cfg, progress=False) == (
        "asp-gym generate 'runs/d x' --num 28 --infeasible-fraction none --max-parts 6 --size-weights 1 2.5 1 1 "
        "--seed 7 --no-progress --resume")
