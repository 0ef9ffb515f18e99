"""Generating expert-labelled datasets: shard tasks, worker processes, atomic and resumable writes.

:func:`generate_dataset` writes the directory format described in :mod:`experts.dataset` (which reads it
back): ``manifest.json`` plus gzip JSON Lines shards. What a dataset holds is fixed by a
:class:`GenerationConfig` and the number of assemblies; the output path, resuming, the progress bar and
``max_new_shards`` only decide how the work is done.

Generation and determinism
==========================

Shard ``i`` holds records ``i * shard_size`` .. and has fixed quotas of feasible and infeasible
assemblies (the requested fraction spread exactly over the records). Its content is a pure function of
``params`` and ``i``: a Generator seeded with ``SeedSequence([seed, i])`` draws natural-mix assemblies
(size from ``size_weights``, then :meth:`AssemblyGenerator.generate`), labels each with a fresh
:class:`~asp_gym.sim.checker.PlacementChecker` and :func:`~experts.search.solve_table`, and keeps it
while its class's quota is open. So the dataset does not depend on the number of workers or on
interruptions. Shards and the manifest are written to a temporary file and ``os.replace``-d; a killed
run loses at most the shards in flight, and ``resume=True`` regenerates exactly those.

Every argument is checked before anything is written: a bad one raises :class:`ValueError` (or
:class:`~experts.dataset.DatasetError`) naming it, and leaves the disk untouched.

Concurrency and interrupts
==========================

A run holds an exclusive lock on its directory (``.generate.lock``, an ``flock`` on a file that records
the owner's pid, host, start time and command) from before it reads the manifest until it returns, so a
second run into the same directory -- with other parameters, or the same ones with ``resume`` -- fails
at once with :class:`~experts.dataset.DatasetLockedError` naming the owner, instead of interleaving
shards. The kernel releases the lock when its owner dies, so a lock file left by a killed run is stale:
the next run detects that, says so (a ``RuntimeWarning`` naming the dead owner) and takes it over; a lock
file written on another host is never taken over (the message names it, to be removed by hand).

On SIGINT (Ctrl-C) or SIGTERM the run stops its workers (which ignore SIGINT themselves and die with
their parent), keeps every finished shard (a manifest write in progress completes first), and raises
:class:`GenerationInterrupted` saying how many shards are kept and how to resume.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from asp_gym.assembly import MAX_ASSEMBLY_PARTS
from asp_gym.checks import check_int
from asp_gym.errors import Interrupted
from experts.dataset import (
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST,
    DatasetError,
    DatasetLockedError,
    read_manifest,
    shard_is_intact,
)
from experts.shards import ShardTask as _ShardTask
from experts.shards import make_shard as _make_shard
from experts.shards import write_shard_file as _atomic_write

if TYPE_CHECKING:
    from asp_gym.sim.robot import RobotSpec

__all__ = ["GenerationConfig", "GenerationResult", "GenerationInterrupted", "generate_dataset", "DEFAULT_SHARD_SIZE",
           "LOCK_FILE"]

DEFAULT_SHARD_SIZE = 250
"""Records per shard file unless :attr:`GenerationConfig.shard_size` says otherwise."""

LOCK_FILE = ".generate.lock"
"""File name of the generation lock inside a dataset directory (present only while a run holds it, or
left by a run that was killed)."""

_GENERATOR_OWN = ("robot", "min_parts", "max_parts")  # AssemblyGenerator fields set from the config itself


# ---------------------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class GenerationConfig:
    """What a generated dataset holds (besides its number of assemblies) and how many processes make it.

    Every field is checked on construction (:class:`ValueError` naming the field; an unknown robot raises
    :class:`~asp_gym.errors.InvalidRobotError`, also a ValueError). ``workers`` does not change the data.

    :param infeasible_fraction: target share of infeasible assemblies in [0, 1]; the natural mix is
        rebalanced by drawing assemblies and keeping each while its class's quota is open. Default 0.1:
        the thesis's 18,000 feasible + 2,000 infeasible. None keeps the natural mix.
    :param min_parts: smallest assembly (parts, >= 1).
    :param max_parts: largest assembly (parts, at most asp_gym.MAX_ASSEMBLY_PARTS).
    :param size_weights: relative frequency of each size min_parts..max_parts among the draws, one
        non-negative weight per size (None: uniform). The kept mix differs where feasibility depends on size.
    :param robot: registered robot name (asp_gym.sim.robot.ROBOTS, e.g. iiwa7, iiwa7_offset, iiwa14).
    :param seed: dataset seed (>= 0); with the other fields it fixes every byte of every shard.
    :param workers: worker processes, or Ray tasks at a time (>= 1; None: all cores, or all the Ray
        cluster's CPUs); shards are the tasks.
    :param shard_size: records per shard file (>= 1).
    :param max_draws_per_record: give up (DatasetError) when a shard needs more than this many draws per
        record to fill its quotas (a class too rare in the natural mix); >= 1.
    :param generator_params: extra AssemblyGenerator arguments (e.g. type_weights); min_parts, max_parts
        and robot come from the fields above. Not a command-line flag.
    :param backend: where the shards are computed: "processes" (this machine's worker processes) or
        "ray" (Ray tasks, pip install 'asp-gym[ray]'; see experts.ray_backend); does not change the data.
    :param address: Ray cluster address for backend "ray" (HOST:PORT as printed by `ray start --head`,
        ray://HOST:PORT or auto); None starts a local Ray cluster of `workers` CPUs for the run.
    """

    infeasible_fraction: float | None = 0.1
    min_parts: int = 3
    max_parts: int = 7
    size_weights: tuple[float, ...] | None = None
    robot: str = "iiwa7"
    seed: int = 0
    workers: int | None = None
    shard_size: int = DEFAULT_SHARD_SIZE
    max_draws_per_record: int = 100
    generator_params: Mapping[str, Any] | None = field(default=None, hash=False)
    backend: str = field(default="processes", metadata={"choices": ("processes", "ray")})
    address: str | None = None

    def __post_init__(self) -> None:
        f = self.infeasible_fraction
        if f is not None and (isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 <= f <= 1.0):
            raise ValueError(f"infeasible_fraction={f!r}: must be a number in [0, 1], or None for the "
                             "natural mix")
        _check_int("min_parts", self.min_parts, 1, "use at least 1 part")
        _check_int("max_parts", self.max_parts, 1, "use at least 1 part")
        if self.max_parts > MAX_ASSEMBLY_PARTS:
            raise ValueError(f"max_parts={self.max_parts}: above asp_gym.MAX_ASSEMBLY_PARTS="
                             f"{MAX_ASSEMBLY_PARTS}; choose max_parts <= {MAX_ASSEMBLY_PARTS}")
        if self.min_parts > self.max_parts:
            raise ValueError(f"min_parts={self.min_parts} > max_parts={self.max_parts}: min_parts must be <= "
                             "max_parts (raise max_parts or lower min_parts)")
        if self.size_weights is not None:
            sizes = list(range(self.min_parts, self.max_parts + 1))
            try:
                w = tuple(float(x) for x in self.size_weights)
            except (TypeError, ValueError):
                w = ()
            if len(w) != len(sizes) or not all(math.isfinite(x) and x >= 0 for x in w) or sum(w) <= 0:
                raise ValueError(f"size_weights={_show(self.size_weights)}: needs {len(sizes)} non-negative "
                                 f"weights, one per size {sizes[0]}..{sizes[-1]}, not all zero (or None for "
                                 "uniform)")
            object.__setattr__(self, "size_weights", w)
        if not isinstance(self.robot, str):
            raise ValueError(f"robot={self.robot!r}: must be a registered robot name (a string)")
        from asp_gym.sim.robot import get_robot

        get_robot(self.robot)  # InvalidRobotError (a ValueError) listing the known robots
        _check_int("seed", self.seed, 0, "use a seed >= 0")
        if self.workers is not None:
            _check_int("workers", self.workers, 1, "use workers >= 1, or None for all cores")
        _check_int("shard_size", self.shard_size, 1, "use shard_size >= 1")
        _check_int("max_draws_per_record", self.max_draws_per_record, 1, "use max_draws_per_record >= 1")
        if self.generator_params is not None:
            gp = dict(self.generator_params)
            own = sorted(set(gp) & set(_GENERATOR_OWN))
            if own:
                raise ValueError(f"generator_params: {', '.join(own)} cannot be set here; set the "
                                 "GenerationConfig field(s) of the same name instead")
            _generator_params(gp, self.min_parts, self.max_parts)  # validate now, not in a worker
            object.__setattr__(self, "generator_params", gp)
        from experts.ray_backend import check_backend_args

        check_backend_args(self.backend, self.address)  # no connection yet: generate_dataset probes the address


def _show(v: Any) -> str:
    return repr(tuple(v)) if isinstance(v, (list, tuple)) else repr(v)


def _check_int(name: str, value: Any, lo: int, fix: str) -> None:
    check_int(f"GenerationConfig.{name}", value, lo=lo, hint=fix)


def _generator_params(extra: Mapping[str, Any] | None, min_parts: int, max_parts: int) -> dict[str, Any]:
    """The full AssemblyGenerator arguments (without the robot), in manifest order; checked."""
    from asp_gym.generator import AssemblyGenerator

    gparams = {f.name: getattr(AssemblyGenerator(), f.name) for f in dataclasses.fields(AssemblyGenerator)
               if f.name not in _GENERATOR_OWN}
    gparams.update(extra or {})
    gparams.update(min_parts=min_parts, max_parts=max_parts)
    try:
        AssemblyGenerator(**gparams)
    except TypeError as exc:
        raise ValueError(f"generator_params: {exc}; see asp_gym.generator.AssemblyGenerator for its "
                         "arguments") from None
    except ValueError as exc:
        raise ValueError(f"generator_params: {exc}") from None
    return gparams


@dataclass(frozen=True)
class GenerationResult:
    """Summary of a :func:`generate_dataset` call.

    :param path: the dataset directory.
    :param num_shards: shards in the complete dataset.
    :param shards_done: shards finished so far (including earlier runs).
    :param shards_generated: shards generated by this call.
    :param num_records: records in finished shards.
    :param num_feasible: feasible records in finished shards.
    :param draws: natural-mix assemblies drawn (and labelled) for the finished shards.
    :param elapsed_s: wall time of this call [s].
    :param complete: every shard is done.
    """

    path: Path
    num_shards: int
    shards_done: int
    shards_generated: int
    num_records: int
    num_feasible: int
    draws: int
    elapsed_s: float
    complete: bool

    @property
    def num_infeasible(self) -> int:
        return self.num_records - self.num_feasible


def _quotas(num: int, shard_size: int, frac: Fraction | None) -> list[tuple[int, int, int | None]]:
    """(start, num_records, num_infeasible) per shard; the infeasible total is round(num * frac)."""
    out = []
    for start in range(0, num, shard_size):
        stop = min(num, start + shard_size)
        if frac is None:
            out.append((start, stop - start, None))
        else:
            inf = math.floor(stop * frac + Fraction(1, 2)) - math.floor(start * frac + Fraction(1, 2))
            out.append((start, stop - start, inf))
    return out


def _write_manifest(path: Path, m: dict[str, Any]) -> None:
    m["shards"].sort(key=lambda s: s["index"])
    m["complete"] = len(m["shards"]) == m["num_shards"]
    _atomic_write(path / MANIFEST, (json.dumps(m, indent=2) + "\n").encode("utf-8"))


# ---------------------------------------------------------------------------------------- checks
def _resolve_robot(robot: str | RobotSpec | None, default: str) -> RobotSpec:
    """The RobotSpec to label with: ``robot`` (a registered name, or a RobotSpec of a registered robot,
    e.g. moved with :meth:`~asp_gym.sim.robot.RobotSpec.with_base`), else the config's ``default``."""
    from asp_gym.sim.robot import ROBOTS, RobotSpec, get_robot

    if robot is None:
        return get_robot(default)
    if isinstance(robot, str):
        return get_robot(robot)  # InvalidRobotError (a ValueError) listing the known robots
    if not isinstance(robot, RobotSpec):
        raise ValueError(f"robot={robot!r}: must be a registered robot name or an asp_gym RobotSpec")
    reg = ROBOTS.get(robot.name)
    if reg is None or dataclasses.replace(robot, base_pos_m=reg.base_pos_m, base_yaw_deg=reg.base_yaw_deg) != reg:
        raise ValueError(f"robot={robot.name!r}: a RobotSpec must be a registered robot "
                         f"({', '.join(sorted(ROBOTS))}) with at most its base pose changed, so the dataset "
                         "can name it; register it first")
    return robot


def _check_path(path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise ValueError(f"path={str(path)!r}: is an existing file, not a directory; choose a new directory "
                         "for the dataset")
    target = path if path.exists() else None
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"path={str(path)!r}: {str(parent)!r} is a file, not a directory; choose a "
                                 "path inside a directory")
            target = target or parent
            break
    if target is not None and not os.access(target, os.W_OK | os.X_OK):
        raise ValueError(f"path={str(path)!r}: directory {str(target)!r} is not writable; choose another path")


def _manifest_params(num: int, cfg: GenerationConfig, spec: RobotSpec, gparams: dict[str, Any]) -> dict[str, Any]:
    """The manifest's ``params``: everything a shard's content depends on (in the on-disk key order)."""
    n_sizes = cfg.max_parts - cfg.min_parts + 1
    w = np.ones(n_sizes) if cfg.size_weights is None else np.asarray(cfg.size_weights, dtype=float)
    return {
        "num_assemblies": int(num),
        "infeasible_fraction": cfg.infeasible_fraction,
        "min_parts": cfg.min_parts,
        "max_parts": cfg.max_parts,
        "size_weights": [float(x) for x in w / w.sum()],
        "robot": spec.name,
        "robot_spec": {"base_pos_m": list(spec.base_pos_m), "base_yaw_deg": spec.base_yaw_deg, "mjcf": spec.mjcf},
        "seed": int(cfg.seed),
        "shard_size": int(cfg.shard_size),
        "generator": json.loads(json.dumps(gparams, default=list)),
        "max_draws_per_record": int(cfg.max_draws_per_record),
    }


# ---------------------------------------------------------------------------------------- generation
def _main_module_is_spawn_safe() -> bool:
    """Whether ``spawn`` workers can start: they re-import the ``__main__`` script, so a script that calls
    :func:`generate_dataset` at top level without an ``if __name__ == "__main__":`` guard would make every
    worker start a generation of its own (and the pool would never finish)."""
    main = sys.modules.get("__main__")
    file = getattr(main, "__file__", None)
    if not file or getattr(main, "__spec__", None) is not None:  # interactive, -c, or run as a module (-m, entry point)
        return True
    try:
        text = Path(file).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return True
    return "__name__" in text and "__main__" in text


class GenerationInterrupted(Interrupted):
    """:func:`generate_dataset` stopped on SIGINT or SIGTERM; the finished shards are kept.

    :ivar result: the :class:`GenerationResult` of the shards finished so far (``complete`` is False).
    """

    def __init__(self, message: str, signum: int, result: GenerationResult) -> None:
        super().__init__(message, signum)
        self.result = result


# ---------------------------------------------------------------------------------------- the lock
def _process_start(pid: int) -> str | None:
    """An identifier of when process ``pid`` started (Linux: /proc start time), to tell a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _describe_owner(owner: dict[str, Any]) -> str:
    bits = [f"pid {owner.get('pid', '?')} on host {owner.get('host', '?')!r}"]
    if owner.get("started"):
        bits.append(f"since {owner['started']}")
    if owner.get("command"):
        bits.append(f"running {owner['command']!r}")
    return ", ".join(bits)


class _DirectoryLock:
    """The exclusive generation lock of a dataset directory (see the module docstring). POSIX only."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / LOCK_FILE
        self._fd: int | None = None

    @staticmethod
    def _read(fd: int) -> dict[str, Any]:
        try:
            data = os.pread(fd, 4096, 0)
            owner = json.loads(data.decode("utf-8")) if data.strip() else {}
        except (OSError, ValueError):
            return {"pid": "?", "host": "?", "note": "unreadable lock file"}
        return owner if isinstance(owner, dict) else {}

    def _busy(self, owner: dict[str, Any]) -> DatasetLockedError:
        return DatasetLockedError(f"{self.path.parent}: another generation is writing this dataset "
                                  f"({_describe_owner(owner)}); wait for it to finish, or generate into another "
                                  "directory")

    def busy_error(self) -> DatasetLockedError | None:
        """The error to raise if another process holds the lock now (checked without writing), else None."""
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return self._busy(self._read(fd))
        finally:
            os.close(fd)
        return None

    def acquire(self) -> None:
        import fcntl

        me = socket.gethostname()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise DatasetLockedError(f"{self.path}: cannot create the generation lock ({exc.strerror or exc}); "
                                         "is the dataset directory writable?") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                owner = self._read(fd)
                os.close(fd)
                raise self._busy(owner) from None
            try:  # the last owner may have removed the file between our open() and flock(): retry then
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = self._read(fd)
        if previous and previous.get("host") not in (None, me):
            os.close(fd)
            raise DatasetLockedError(
                f"{self.path}: lock file of {_describe_owner(previous)}, written on another host, whether that "
                f"run still goes on cannot be checked from {me!r}; if it does not, remove {self.path} and rerun")
        if previous:
            warnings.warn(f"{self.path}: took over a stale lock of {_describe_owner(previous)}: that process "
                          "ended without releasing it (killed?); the shards it had not finished are regenerated",
                          RuntimeWarning, stacklevel=3)
        pid = os.getpid()
        owner = {"pid": pid, "host": me, "process_start": _process_start(pid),
                 "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                 "command": " ".join(sys.argv) if sys.argv and sys.argv[0] else "python"}
        data = (json.dumps(owner) + "\n").encode("utf-8")
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still holding it, so no one locks a removed file
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> _DirectoryLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


# ---------------------------------------------------------------------------------------- interrupts
class _Stop(KeyboardInterrupt):
    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _StopOnSignals:
    """In the main thread, SIGINT and SIGTERM raise :class:`_Stop` (deferred while in :meth:`critical`);
    the previous handlers are restored on exit. Elsewhere it does nothing."""

    def __init__(self) -> None:
        self._old: dict[int, Any] = {}
        self._critical = False
        self._pending: int | None = None

    def _handler(self, signum, frame) -> None:
        if self._critical:
            self._pending = signum
            return
        raise _Stop(signum)

    def __enter__(self) -> _StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    @contextlib.contextmanager
    def critical(self) -> Iterator[None]:
        """A block a signal does not interrupt: it is handled when the block ends."""
        self._critical = True
        try:
            yield
        finally:
            self._critical = False
        if self._pending is not None:
            signum, self._pending = self._pending, None
            raise _Stop(signum)


def _init_worker(parent: int) -> None:
    """Pool worker start: ignore Ctrl-C (the parent stops the pool) and die with the parent (Linux), so a
    killed run leaves no worker writing shards behind it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)


# ---------------------------------------------------------------------------------------- dispatch
def _dispatch_shards(tasks: list[_ShardTask], config: GenerationConfig, n_workers: int,
                     path: Path) -> Iterator[dict[str, Any]]:
    """Compute ``tasks`` on ``config.backend`` and yield each shard's manifest entry as soon as its file is
    written (in any order). The one place that decides where shards are computed."""
    if config.backend == "ray":  # Ray tasks; the shards are written here, by the same atomic write
        from experts.ray_backend import run_shards

        yield from run_shards(tasks, path, workers=config.workers, address=config.address)
    elif n_workers == 1 or len(tasks) <= 1:
        for task in tasks:
            yield _make_shard(task)
    else:
        ctx = multiprocessing.get_context("spawn")  # MuJoCo state must not be forked
        # Workers start with SIGINT blocked (the mask survives exec), so a Ctrl-C while they import is
        # ignored by them; _init_worker then ignores it for good.
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            pool = ctx.Pool(min(n_workers, len(tasks)), initializer=_init_worker, initargs=(os.getpid(),))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        with pool:  # on any exit, including an interrupt, terminate() stops the workers
            yield from pool.imap_unordered(_make_shard, tasks, chunksize=1)


def generate_dataset(
    path: str | os.PathLike,
    num_assemblies: int = 20_000,
    config: GenerationConfig | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    max_new_shards: int | None = None,
    seed: int | None = None,
    workers: int | None = None,
    shard_size: int | None = None,
    min_parts: int | None = None,
    max_parts: int | None = None,
    robot: str | RobotSpec | None = None,
    backend: str | None = None,
    address: str | None = None,
) -> GenerationResult:
    """Generate an expert-labelled dataset of random assemblies (format: :mod:`experts.dataset`).

    Every argument is checked before anything is written to disk.

    :param path: output directory (created; must not hold a dataset unless ``resume``; must not be a file).
    :param num_assemblies: number of assemblies (records), >= 1.
    :param config: what to generate (None: ``GenerationConfig()``, the thesis's mix).
    :param resume: continue an interrupted generation in ``path`` (the parameters must match).
    :param progress: show a tqdm progress bar (on stderr).
    :param max_new_shards: stop after generating this many shards (>= 0; for chunked runs and tests;
        resume later).
    :param seed: overrides ``config.seed`` when given.
    :param workers: overrides ``config.workers`` when given.
    :param shard_size: overrides ``config.shard_size`` when given.
    :param min_parts: overrides ``config.min_parts`` when given.
    :param max_parts: overrides ``config.max_parts`` when given.
    :param robot: overrides ``config.robot`` when given: a registered name, or a RobotSpec of a registered
        robot whose base pose may differ (e.g. ``get_robot("iiwa7").with_base((0.1, 0.0, 0.0))``; the
        manifest records the pose and :attr:`Dataset.robot <experts.dataset.Dataset.robot>` restores it).
    :param backend: overrides ``config.backend`` when given: ``"processes"`` or ``"ray"`` (the same bytes).
    :param address: overrides ``config.address`` when given: the Ray cluster (see :mod:`experts.ray_backend`).
    :raises ValueError: for a bad argument (named in the message), before anything is written.
    :raises DatasetError: when ``path`` already holds a dataset and ``resume`` is false, when resuming with
        different parameters, or when a quota cannot be filled.
    :raises DatasetLockedError: when another run is generating into ``path`` (see the module docstring).
    :raises GenerationInterrupted: on SIGINT/SIGTERM, after stopping the workers; finished shards are kept.
    """
    import asp_gym

    t0 = time.perf_counter()
    # ------------------------------------------------------------------ checks (nothing written yet)
    if config is None:
        config = GenerationConfig()
    elif not isinstance(config, GenerationConfig):
        raise ValueError(f"config={config!r}: must be an experts.GenerationConfig (or None for the defaults)")
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path={path!r}: must be a directory path (str or os.PathLike)")
    _check_int("num_assemblies", num_assemblies, 1, "generate at least 1 assembly")
    if max_new_shards is not None:
        _check_int("max_new_shards", max_new_shards, 0, "use max_new_shards >= 0, or None for all shards")
    spec = _resolve_robot(robot, config.robot)
    overrides = {k: v for k, v in (("seed", seed), ("workers", workers), ("shard_size", shard_size),
                                   ("min_parts", min_parts), ("max_parts", max_parts), ("backend", backend),
                                   ("address", address)) if v is not None}
    if spec.name != config.robot:
        overrides["robot"] = spec.name
    if overrides:
        if "min_parts" in overrides or "max_parts" in overrides:
            n_old = config.max_parts - config.min_parts + 1
            n_new = overrides.get("max_parts", config.max_parts) - overrides.get("min_parts", config.min_parts) + 1
            if config.size_weights is not None and n_new != n_old:
                raise ValueError(f"min_parts/max_parts override the config's size range, but its size_weights "
                                 f"has {n_old} weights; set size_weights for the new range in the config")
        config = dataclasses.replace(config, **overrides)  # re-checks every field
    path = Path(path)
    _check_path(path)
    num = int(num_assemblies)
    gparams = _generator_params(config.generator_params, config.min_parts, config.max_parts)
    params = _manifest_params(num, config, spec, gparams)
    sizes = tuple(range(config.min_parts, config.max_parts + 1))
    w = tuple(params["size_weights"])
    frac = None if config.infeasible_fraction is None else Fraction(str(config.infeasible_fraction))
    quotas = _quotas(num, config.shard_size, frac)
    n_inf = None if frac is None else sum(q[2] for q in quotas)
    n_workers = (os.cpu_count() or 1) if config.workers is None else int(config.workers)
    if (path / MANIFEST).exists() and not resume:  # checked again under the lock
        busy = _DirectoryLock(path).busy_error()
        if busy is not None:
            raise busy
        raise DatasetError(f"{path / MANIFEST}: a dataset already exists here; pass resume=True "
                           "(--resume) to continue it, or choose another path")
    if config.backend == "ray":
        from experts.ray_backend import check_backend

        check_backend(config.backend, config.address)  # Ray installed, the cluster answers (nothing written yet)
    from tqdm.auto import tqdm

    # ------------------------------------------------------------------ writing (under the lock)
    path.mkdir(parents=True, exist_ok=True)
    with _DirectoryLock(path), _StopOnSignals() as stop:
        if (path / MANIFEST).exists():
            if not resume:
                raise DatasetError(f"{path / MANIFEST}: a dataset already exists here; pass resume=True "
                                   "(--resume) to continue it, or choose another path")
            manifest = read_manifest(path)
            now = dict(json.loads(json.dumps(params)), package_version=asp_gym.__version__)
            disk = dict(manifest["params"], package_version=manifest.get("package_version"))
            diffs = [f"{k}: on disk {disk.get(k)!r}, now {now.get(k)!r}"
                     for k in sorted(set(now) | set(disk)) if disk.get(k) != now.get(k)]
            if diffs:
                raise DatasetError(f"{path / MANIFEST}: cannot resume with different arguments "
                                   f"({'; '.join(diffs)})")
            # keep only shards whose files are intact; the rest are regenerated (identically)
            manifest["shards"] = [s for s in manifest["shards"] if shard_is_intact(path, s)]
        else:
            manifest = {
                "format": FORMAT_NAME,
                "format_version": FORMAT_VERSION,
                "package_version": asp_gym.__version__,
                "params": params,
                "requested": {
                    "num_assemblies": num,
                    "num_feasible": None if n_inf is None else num - n_inf,
                    "num_infeasible": n_inf,
                },
                "num_shards": len(quotas),
                "shards": [],
                "complete": False,
            }
        for tmp in path.glob(".*.tmp-*"):  # leftovers of a killed run
            tmp.unlink()
        with stop.critical():
            _write_manifest(path, manifest)

        done = {s["index"] for s in manifest["shards"]}
        pending = [i for i in range(len(quotas)) if i not in done]
        if max_new_shards is not None:
            pending = pending[: int(max_new_shards)]
        tasks = [
            _ShardTask(i, quotas[i][0], quotas[i][1], quotas[i][2], int(config.seed), sizes, w, gparams, spec,
                       int(config.max_draws_per_record) * quotas[i][1], str(path))
            for i in pending
        ]
        if config.backend == "processes" and n_workers > 1 and len(tasks) > 1 and not _main_module_is_spawn_safe():
            warnings.warn(f"generate_dataset: generating in this process, not in {n_workers} workers: the script "
                          f"{sys.modules['__main__'].__file__} has no 'if __name__ == \"__main__\":' guard, which "
                          "worker processes (started with 'spawn') need; add the guard to use the workers",
                          RuntimeWarning, stacklevel=2)
            n_workers = 1
        bar = tqdm(total=num, initial=sum(s["num_records"] for s in manifest["shards"]),
                   unit="asm", desc=f"generate {path.name}", disable=not progress, dynamic_ncols=True)
        generated = 0

        def finish(entry: dict[str, Any]) -> None:
            nonlocal generated
            with stop.critical():  # a signal now waits until the manifest lists the shard
                manifest["shards"].append(entry)
                _write_manifest(path, manifest)
                generated += 1
            bar.update(entry["num_records"])
            draws = sum(s["draws"] for s in manifest["shards"])
            nat = sum(v[0] for s in manifest["shards"] for v in s["drawn_by_size"].values()) / max(draws, 1)
            bar.set_postfix(shards=f"{len(manifest['shards'])}/{len(quotas)}", natural_feasible=f"{nat:.0%}")

        def result() -> GenerationResult:
            shards = manifest["shards"]
            return GenerationResult(
                path=path,
                num_shards=len(quotas),
                shards_done=len(shards),
                shards_generated=generated,
                num_records=sum(s["num_records"] for s in shards),
                num_feasible=sum(s["num_feasible"] for s in shards),
                draws=sum(s["draws"] for s in shards),
                elapsed_s=time.perf_counter() - t0,
                complete=manifest["complete"],
            )

        shards_iter = _dispatch_shards(tasks, config, n_workers, path)
        try:
            for entry in shards_iter:
                finish(entry)
        except _Stop as exc:
            shards_iter.close()  # stop the workers now (the pool's exit terminates them)
            res = result()
            raise GenerationInterrupted(
                f"generation of {path} stopped by {signal.Signals(exc.signum).name}: {res.shards_done} of "
                f"{res.num_shards} shards ({res.num_records} assemblies) are finished and kept; continue with "
                "generate_dataset(..., resume=True) or `asp-gym generate PATH --resume` and the same options",
                exc.signum, res) from None
        finally:
            bar.close()
        return result()
