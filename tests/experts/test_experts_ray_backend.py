"""Dataset generation on the Ray backend (experts/ray_backend.py): the same bytes as the process backend,
resume, a killed driver, retries, and the errors for a bad backend, address or a missing Ray.

One local Ray cluster (``ray.init(num_cpus=2)``, the ``ray_cluster`` fixture of tests/conftest.py) serves
the tests of a test process; the CLI runs in subprocesses join it through ``--address``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from asp_gym.errors import exit_code_for
from experts import DatasetError, GenerationConfig, generate_dataset, load_dataset
from experts.ray_backend import MAX_RETRIES, map_unordered
from experts.shard_reader import shard_is_intact

pytestmark = pytest.mark.slow  # a Ray cluster takes seconds to start


def digests(path: Path) -> dict[str, str]:
    """sha256 of every file of a dataset directory (shards and manifest)."""
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(path.iterdir()) if f.is_file()}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "experts.cli", *args]


def _env() -> dict[str, str]:
    return dict(os.environ, MUJOCO_GL="egl", PYTHONWARNINGS="ignore")


@pytest.mark.parametrize("workers", [1, 2])
def test_ray_writes_the_bytes_of_the_process_backend(ray_cluster, reference, small_config, tmp_path, workers):
    path = tmp_path / f"ray{workers}"
    res = generate_dataset(path, 28, small_config, backend="ray", workers=workers, progress=False)
    assert res.complete and res.shards_generated == 4
    assert digests(path) == digests(reference)  # every shard and the manifest


def test_ray_resume_never_recomputes_a_written_shard(ray_cluster, reference, small_config, tmp_path):
    path = tmp_path / "resume"
    config = dataclasses.replace(small_config, backend="ray", workers=2)
    first = generate_dataset(path, 28, config, max_new_shards=2, progress=False)
    assert first.shards_generated == 2 and not first.complete
    written = {f.name: (f.stat().st_ino, f.stat().st_mtime_ns) for f in path.glob("shard-*")}
    assert len(written) == 2
    second = generate_dataset(path, 28, config, resume=True, progress=False)
    assert second.complete and second.shards_generated == 2
    assert all((f.stat().st_ino, f.stat().st_mtime_ns) == written[f.name] for f in path.glob("shard-*")
               if f.name in written)
    assert digests(path) == digests(reference)


def test_killed_driver_loses_nothing_written(ray_cluster, tmp_path):
    path = tmp_path / "killed"
    flags = ["--num", "240", "--shard-size", "6", "--seed", "4", "--min-parts", "3", "--max-parts", "4",
             "--workers", "2", "--backend", "ray", "--address", ray_cluster, "--no-progress"]
    log = tmp_path / "stderr.txt"
    with open(log, "wb") as err:
        proc = subprocess.Popen(_cli("generate", str(path), *flags), env=_env(), stdout=subprocess.DEVNULL,
                                stderr=err)
    manifest = path / "manifest.json"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if manifest.exists() and len(json.loads(manifest.read_text())["shards"]) >= 2:
                break
            time.sleep(0.02)
        assert proc.poll() is None, log.read_text()[-2000:]
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    m = json.loads(manifest.read_text())
    assert 2 <= len(m["shards"]) < m["num_shards"] and not m["complete"]
    assert all(shard_is_intact(path, s) for s in m["shards"])  # everything the manifest lists is whole
    written = {s["file"]: (path / s["file"]).stat().st_mtime_ns for s in m["shards"]}
    config = GenerationConfig(min_parts=3, max_parts=4, seed=4, shard_size=6, backend="ray", workers=2)
    with pytest.warns(RuntimeWarning, match="took over a stale lock"):  # the killed driver's
        res = generate_dataset(path, 240, config, resume=True, progress=False)
    assert res.complete and res.shards_generated == m["num_shards"] - len(written)
    assert all((path / f).stat().st_mtime_ns == t for f, t in written.items())  # not recomputed
    assert len(load_dataset(path)) == 240  # every sha256 checked


def test_a_task_whose_worker_dies_is_retried(ray_cluster, tmp_path):
    def die_once(x: int) -> int:
        marker = tmp_path / f"attempt-{x}"
        if x == 1 and not marker.exists():
            marker.touch()
            os._exit(1)  # the worker process dies, as on a lost node
        return x * 10

    assert MAX_RETRIES >= 1
    assert sorted(map_unordered(die_once, [0, 1, 2], max_in_flight=2)) == [(0, 0), (1, 10), (2, 20)]
    assert (tmp_path / "attempt-1").exists()


def test_a_task_error_is_raised_as_itself_and_not_retried(ray_cluster, tmp_path):
    def fails(x: int) -> int:
        with open(tmp_path / "attempts", "a") as f:
            f.write("x")
        raise DatasetError(f"shard {x}: quota out of reach")

    with pytest.raises(DatasetError, match="shard 0: quota out of reach"):
        list(map_unordered(fails, [0]))
    assert (tmp_path / "attempts").read_text() == "x"


def test_cli_unreachable_address_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    proc = subprocess.run(_cli("generate", str(out), "--num", "10", "--backend", "ray", "--address", "127.0.0.1:1",
                               "--no-progress"), env=_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == exit_code_for(ConnectionError()), proc.stderr[-2000:]  # an OS error (no cluster)
    assert proc.stderr.startswith("asp-gym generate: error: address='127.0.0.1:1': no Ray cluster answers")
    assert "ray start --head" in proc.stderr and proc.stderr.count("\n") == 1 and not out.exists()


def test_cli_address_where_no_ray_listens_is_one_line_without_rays_log(tmp_path):
    # issue 19 item 11: ray.init retried a port that accepts TCP but is no Ray cluster for minutes, printing
    # three lines of Ray's C++ log per round before its error
    listener = socket.create_server(("127.0.0.1", 0))  # accepts connections (the kernel's backlog), says nothing
    out = tmp_path / "never"
    try:
        port = listener.getsockname()[1]
        proc = subprocess.run(_cli("generate", str(out), "--num", "10", "--backend", "ray", "--address",
                                   f"127.0.0.1:{port}", "--no-progress"), env=_env(), capture_output=True,
                              text=True, timeout=90)
    finally:
        listener.close()
    assert proc.returncode == exit_code_for(ConnectionError()), proc.stderr[-2000:]
    assert proc.stderr == (f"asp-gym generate: error: address='127.0.0.1:{port}': something listens there, but "
                           "not a Ray cluster (no gRPC answer within 5 s); check the port `ray start --head` "
                           "printed, or omit the address for a local cluster\n")
    assert not out.exists()


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"backend": "dask"}, "backend='dask': unknown backend; choose one of processes, ray"),
    ({"address": "10.0.0.1:6379"}, "the address is for backend='ray'"),
    ({"backend": "ray", "address": "nonsense"}, "address='nonsense': not a Ray cluster address"),
    ({"backend": "ray", "address": ""}, "must be a Ray cluster address"),
])
def test_bad_backend_arguments_are_refused_before_writing(tmp_path, kwargs, match):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=match):
        generate_dataset(out, 10, progress=False, **kwargs)
    assert not out.exists()


def test_missing_ray_says_how_to_install_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if Ray were not installed
    with pytest.raises(ValueError, match=r"needs Ray, which is not installed here: pip install 'asp-gym\[ray\]'"):
        GenerationConfig(backend="ray")
    with pytest.raises(ValueError, match="not installed"):
        generate_dataset(tmp_path / "out", 10, backend="ray", progress=False)
    assert not (tmp_path / "out").exists()
