"""Ray as a backend: dataset shards, and any other independent tasks, run as Ray tasks.

Ray is optional (``pip install 'asp-gym[ray]'``); it is imported only here, and only when a Ray backend is
used. The rest of the package knows two backends (:data:`BACKENDS`): ``"processes"``, this machine's
worker processes, and ``"ray"``, a Ray cluster:

* no ``address``: a fresh local cluster is started for the call (``ray.init(address="local",
  num_cpus=workers)``) and shut down after it;
* ``address="HOST:PORT"`` (what ``ray start --head`` prints), ``"ray://HOST:PORT"`` (Ray Client) or
  ``"auto"`` (the cluster started on this machine by ``ray start``): that cluster is used;
* when the process already called ``ray.init``, that session is used as it is (and left running).

Every task asks for ``num_cpus`` of the cluster (Ray's own scheduling: no task runs without its CPUs),
and Ray re-runs a task whose worker process or node died up to :data:`MAX_RETRIES` times, and a task
that raised one of :data:`RETRY_EXCEPTIONS` (transient: disk, memory) as often. An error raised by the
task's own code otherwise (a :class:`~experts.errors.DatasetError`, a ValueError) is deterministic: it is
raised again in the caller as itself, not retried.

For dataset generation (:func:`run_shards`) a task computes a shard with exactly the code the process
backend runs (:func:`experts.shards.make_shard`, into a scratch directory of the node it runs on) and
returns the file's bytes; the driver checks them against the shard's sha256 and writes them with the same
atomic write. So the dataset's bytes do not depend on the backend, the number of workers or nodes, and
only the driver's machine needs the output directory.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import socket
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

__all__ = ["BACKENDS", "MAX_RETRIES", "RETRY_EXCEPTIONS", "RAY_INSTALL_HINT", "check_backend_args", "check_backend",
           "ray_session", "map_unordered", "run_shards", "task_options"]

BACKENDS = ("processes", "ray")
"""Where independent tasks run: this machine's worker processes, or a Ray cluster."""
MAX_RETRIES = 3
"""Ray's ``max_retries`` of every task: re-runs after the worker process or node died (and after a
:data:`RETRY_EXCEPTIONS` error)."""
RETRY_EXCEPTIONS: tuple[type[BaseException], ...] = (OSError, MemoryError)
"""Errors of a task's own code that Ray retries (transient: the node's disk or memory)."""
RAY_INSTALL_HINT = "pip install 'asp-gym[ray]'"
PROBE_TIMEOUT_S = 5.0
"""How long :func:`check_backend` waits for a TCP connection to a cluster address [s]."""

_CONNECTED = False  # this module connected the process to a cluster (check_backend) and disconnects it


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError(f"backend='ray' needs Ray, which is not installed here: {RAY_INSTALL_HINT} "
                         "(or use backend='processes')") from None
    return ray


def _host_port(address: str) -> tuple[str, int]:
    """``(host, port)`` of ``HOST:PORT`` or ``ray://HOST:PORT``; ValueError naming the address otherwise."""
    parts = urlsplit(address if "://" in address else f"//{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if parts.scheme not in ("", "ray") or not host or port is None:
        raise ValueError(f"address={address!r}: not a Ray cluster address; use HOST:PORT (as printed by "
                         "`ray start --head`), ray://HOST:PORT (Ray Client) or 'auto'")
    return host, port


def check_backend_args(backend: Any, address: Any) -> None:
    """Check a backend choice without connecting to anything: ``backend`` is one of :data:`BACKENDS`,
    ``address`` (a non-empty string) is given only with ``"ray"``, and Ray is installed for ``"ray"``.

    :param backend: ``"processes"`` or ``"ray"``.
    :param address: None (for ``"ray"``: a local cluster for the run), ``HOST:PORT``, ``ray://HOST:PORT``
        or ``"auto"``.
    :raises ValueError: naming what is wrong and how to fix it.
    """
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: unknown backend; choose one of {', '.join(BACKENDS)}")
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ValueError(f"address={address!r}: must be a Ray cluster address (a string such as HOST:PORT), "
                         "or None for a local cluster")
    if backend != "ray":
        if address is not None:
            raise ValueError(f"address={address!r} is given, but backend={backend!r}: the address is for "
                             "backend='ray' (pass --backend ray, or drop --address)")
        return
    _import_ray()
    if address is not None and address not in ("auto", "local"):
        _host_port(address)


def check_backend(backend: Any, address: Any) -> None:
    """:func:`check_backend_args`, and for ``"ray"`` with an ``address``, that a cluster answers there: the
    address is probed (TCP, :data:`PROBE_TIMEOUT_S`), then connected to; the connection is kept for the
    run (:func:`ray_session` or :func:`run_shards` ends it). Called before any work or write.

    :raises ValueError: as :func:`check_backend_args`.
    :raises ConnectionError: when no Ray cluster answers at ``address``.
    """
    global _CONNECTED
    check_backend_args(backend, address)
    if backend != "ray":
        return
    import ray

    if address is None or address == "local" or ray.is_initialized():
        return
    if address != "auto":
        host, port = _host_port(address)
        try:
            answers = _answers_grpc(host, port)
        except OSError as exc:
            raise ConnectionError(f"address={address!r}: no Ray cluster answers there ({exc}); start one with "
                                  "`ray start --head` on that machine and pass the address it prints, or omit "
                                  "the address for a local cluster") from None
        if not answers:  # Ray would retry for minutes, logging three lines a round, before giving up
            raise ConnectionError(f"address={address!r}: something listens there, but not a Ray cluster (no gRPC "
                                  f"answer within {PROBE_TIMEOUT_S:g} s); check the port `ray start --head` "
                                  "printed, or omit the address for a local cluster")
    try:
        with _stderr_shown_only_on_success():
            ray.init(address=address, logging_level="WARNING", log_to_driver=True)
    except ConnectionError as exc:
        raise ConnectionError(f"address={address!r}: {_first_line(exc)}; start a cluster with `ray start "
                              "--head`, or omit the address for a local cluster") from None
    except RuntimeError as exc:  # e.g. a Ray or Python version mismatch between driver and cluster
        raise ConnectionError(f"address={address!r}: cannot join this Ray cluster: {_first_line(exc)}") from None
    _CONNECTED = True


def _disconnect() -> None:
    """End the connection :func:`check_backend` made, if any."""
    global _CONNECTED
    if _CONNECTED:
        _CONNECTED = False
        import ray

        ray.shutdown()


# The client connection preface of HTTP/2 (RFC 9113, section 3.4) and an empty SETTINGS frame: a gRPC server
# (Ray's GCS, or a Ray Client server) answers with its own SETTINGS frame.
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_HTTP2_SETTINGS = 4


def _answers_grpc(host: str, port: int) -> bool:
    """Whether a gRPC (HTTP/2) server answers at ``host:port`` within :data:`PROBE_TIMEOUT_S`.

    :raises OSError: when nothing accepts a TCP connection there.
    """
    with socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S) as conn:
        try:
            conn.sendall(_HTTP2_PREFACE)
            head = b""
            while len(head) < 9:  # a frame header: length (3 bytes), type, flags, stream id (4)
                chunk = conn.recv(9 - len(head))
                if not chunk:
                    return False
                head += chunk
        except OSError:  # a timeout, or the peer reset the connection
            return False
    return head[3] == _HTTP2_SETTINGS


@contextlib.contextmanager
def _stderr_shown_only_on_success() -> Iterator[None]:
    """Hold back what is written to file descriptor 2 (Ray's C++ core logs there directly) while the block
    runs: written out after it when it succeeds, dropped when it raises (the one-line error says it all)."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to redirect
        yield
        return
    succeeded = False
    with tempfile.TemporaryFile() as held:
        try:
            sys.stderr.flush()
            os.dup2(held.fileno(), 2)
            yield
            succeeded = True
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        data = held.read() if succeeded else b""
    if data:
        os.write(2, data)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None, *, keep_open: bool = False
                ) -> Iterator[Any]:
    """The Ray session to run tasks in (yields the ``ray`` module).

    An existing session of this process (``ray.init`` called before, or :func:`check_backend` connected)
    is used; it is ended on exit only when :func:`check_backend` started it. Otherwise, with ``address``
    None or ``"local"``, a fresh local cluster of ``num_cpus`` CPUs (None: all cores) is started and shut
    down on exit; with another address, :func:`check_backend` connects first.

    :param address: see :func:`check_backend`.
    :param num_cpus: CPUs of a local cluster started here (>= 1; None: all cores).
    :param keep_open: leave a session started or connected here open for later calls (Ray ends it when
        the process exits): for scripts that run several batches of tasks.
    """
    global _CONNECTED
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        if address is None or address == "local":
            ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False,
                     logging_level="WARNING")
            started = True
        else:
            check_backend("ray", address)
    try:
        yield ray
    finally:
        if keep_open:
            _CONNECTED = False  # (no longer this module's to end)
        else:
            if started:
                ray.shutdown()
            _disconnect()


def task_options(num_cpus: float = 1) -> dict[str, Any]:
    """The ``.options(...)`` of every task here: ``num_cpus``, :data:`MAX_RETRIES`, :data:`RETRY_EXCEPTIONS`."""
    return {"num_cpus": num_cpus, "max_retries": MAX_RETRIES, "retry_exceptions": list(RETRY_EXCEPTIONS)}


def map_unordered(fn: Callable[[Any], Any], items: Iterable[Any], *, num_cpus: float = 1,
                  max_in_flight: int | None = None) -> Iterator[tuple[int, Any]]:
    """Run ``fn(item)`` for every item as a Ray task; yield ``(position, result)`` as tasks finish.

    Needs a Ray session (:func:`ray_session`). Tasks use :func:`task_options`. An error of the task's own
    code is raised here as itself (not as Ray's wrapper); the tasks still in flight are then cancelled,
    and so they are when the caller stops iterating (closing the generator, e.g. on Ctrl-C).

    :param fn: a picklable function of one argument (a module-level function, or a closure Ray's
        cloudpickle can send).
    :param items: the arguments, one task each.
    :param num_cpus: CPUs each task reserves on the cluster.
    :param max_in_flight: tasks submitted at a time (None: twice the cluster's CPUs / ``num_cpus``).
    """
    import ray

    remote = ray.remote(fn).options(**task_options(num_cpus))
    if max_in_flight is None:
        cpus = float(ray.cluster_resources().get("CPU", 1.0))
        max_in_flight = max(1, int(2 * cpus / max(num_cpus, 1e-9)))
    todo = iter(enumerate(items))
    pending: dict[Any, int] = {}

    def submit() -> None:
        nxt = next(todo, None)
        if nxt is not None:
            pending[remote.remote(nxt[1])] = nxt[0]

    try:
        for _ in range(max(1, int(max_in_flight))):
            submit()
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                if isinstance(cause, Exception):
                    raise cause from None
                raise
            submit()
            yield i, result
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


def _remote_shard(task) -> tuple[dict[str, Any], bytes]:
    """A Ray task: shard ``task`` made by the process backend's own code in a scratch directory of this
    node; returns its manifest entry and the file's bytes."""
    from experts.shards import make_shard

    with tempfile.TemporaryDirectory(prefix="asp_gym-shard-") as tmp:
        entry = make_shard(dataclasses.replace(task, out_dir=tmp))
        data = (Path(tmp) / entry["file"]).read_bytes()
    return entry, data


def run_shards(tasks: list, out_dir: str | os.PathLike, *, workers: int | None = None,
               address: str | None = None) -> Iterator[dict[str, Any]]:
    """Generate dataset shards as Ray tasks; each is written by this process (atomically, like the process
    backend) and its manifest entry yielded as soon as it arrives, so a killed driver loses only the
    shards in flight.

    :param tasks: the shard tasks of :func:`experts.generate.generate_dataset`.
    :param out_dir: the dataset directory (on this machine).
    :param workers: shards computed at a time (None: all the cluster's CPUs); also the CPUs of a local
        cluster started here.
    :param address: the cluster (see :func:`check_backend`); None starts a local one.
    :raises DatasetError: as the process backend does, e.g. when a shard's quota cannot be filled.
    """
    from experts.shards import write_shard_file

    if not tasks:
        _disconnect()  # (a connection check_backend made)
        return
    out = Path(out_dir)
    with ray_session(address, workers):
        for _, (entry, data) in map_unordered(_remote_shard, tasks, max_in_flight=workers):
            if hashlib.sha256(data).hexdigest() != entry["sha256"]:  # pragma: no cover (transport damage)
                raise OSError(f"{out / entry['file']}: the bytes received from the Ray task do not match "
                              "their sha256; rerun with --resume")
            write_shard_file(out / entry["file"], data)
            yield entry
