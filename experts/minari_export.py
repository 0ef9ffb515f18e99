"""Expert demonstrations as a Minari dataset, the format offline-RL and imitation libraries read.

:func:`export_minari` takes the feasible records of an expert dataset (:mod:`experts.dataset`), samples
``sequences_per_assembly`` complete orders of each, uniformly over all its complete orders and seeded
(:meth:`~experts.search.Solution.sample_sequences`), and replays every order through ``AssemblySeq-v0`` (a
``frames3d`` dataset: through ``AssemblySeq3D-v0`` with the dataset's hold budget). Each replay is one Minari
episode:

* ``observations``: the env's Dict observation at reset and after every step (``T + 1`` entries per key;
  the Dict space is stored with the dataset and restored by ``minari.load_dataset``);
* ``actions`` (the parts placed, in order), ``rewards``, ``terminations`` (True at the last step, the
  completed assembly), ``truncations`` (all False);
* ``infos``: ``action_mask`` (int8, the valid actions of every state, ``T + 1`` entries) and ``is_success``;
* the episode's reset ``options``: ``{"assembly": <the assembly as JSON>}``;
  :func:`episode_assembly` turns it back into the :class:`~asp_gym.assembly.Assembly` to reset the env
  with (``env.reset(options={"assembly": ...})``).

The dataset records the env spec (``gym.make("AssemblySeq-v0", min_parts=..., max_parts=..., robot=...,
workspace_features=...)``, so ``MinariDataset.recover_environment()`` rebuilds it), and
``asp-gym==<version>`` as its requirement. Episodes are built as Minari ``EpisodeBuffer`` s directly
(Minari's ``DataCollector`` needs jax) and written with ``minari.create_dataset_from_buffers``.

Where: Minari's datasets root, ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``, checked before any
work (writable, not inside the source dataset). The dataset is first written under a hidden staging
directory of that root (``.asp_gym-export-*``, holding an ``.owner.json`` with the writer's host, pid and
process start time) and then renamed into place, so a failed or killed export leaves no partial dataset
behind. A staging directory left by a killed export (SIGKILL, power loss) is removed by the next export
into that root: one whose owner on this host is no longer running, or, with no owner known on this host,
one in which nothing has changed for an hour; a live concurrent export's is never touched. Minari is
optional: ``pip install 'asp-gym[minari]'``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from asp_gym.errors import OutputPathError
from asp_gym.files import check_output_dir
from experts.dataset import Dataset, load_dataset
from experts.errors import DatasetError
from experts.records import Record

if TYPE_CHECKING:
    from asp_gym.assembly import Assembly

__all__ = ["export_minari", "episode_assembly", "MINARI_INSTALL_HINT"]

MINARI_INSTALL_HINT = "pip install 'asp-gym[minari]'"
ENV_ID = "AssemblySeq-v0"
ENV_ID_3D = "AssemblySeq3D-v0"
"""The env of a frames3d dataset's episodes (with the dataset's hold budget)."""
_STAGING_PREFIX = ".asp_gym-export-"
_OWNER_FILE = ".owner.json"
_STALE_AFTER_S = 3600.0  # a staging directory of unknown owner untouched this long is a leftover


def _import_minari():
    try:
        import minari
    except ImportError:
        raise ValueError(f"exporting to Minari needs the minari package, which is not installed here: "
                         f"{MINARI_INSTALL_HINT}") from None
    return minari


def _check_int(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name}={value!r}: must be an integer >= {lo}")
    return int(value)


def _robot_name(data: Dataset) -> str:
    """The registered robot name the env spec can record (JSON), for the dataset's robot."""
    from asp_gym.sim.robot import get_robot

    robot = data.robot
    if robot is None:
        return "iiwa7"
    if robot != get_robot(robot.name):
        raise ValueError(f"{data.path}: labelled with robot {robot.name!r} at base {robot.base_pos_m} (yaw "
                         f"{robot.base_yaw_deg} deg), not its registered pose; a Minari env spec records the "
                         "robot by name, so register that robot pose first (asp_gym.sim.robot) and export a "
                         "dataset generated with it")
    return robot.name


def _minari_root() -> Path:
    """Minari's datasets root, as ``minari.storage.get_dataset_path`` finds it (without creating it)."""
    env = os.environ.get("MINARI_DATASETS_PATH")
    return Path(env) if env is not None else Path.home() / ".minari" / "datasets"


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` (Linux ``/proc/<pid>/stat`` field 22), or None where unknown;
    with the pid it names a process uniquely, so a reused pid is not taken for the export that died."""
    try:
        with open(f"/proc/{int(pid)}/stat", "rb") as fh:
            data = fh.read()
    except OSError:
        return None
    fields = data[data.rfind(b")") + 2:].split()  # after the command name, which may hold spaces
    return fields[19].decode() if len(fields) > 19 else None


def _owner_alive(owner: dict[str, Any]) -> bool:
    pid = owner.get("pid")
    if isinstance(pid, bool) or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: another user's live process
        return True
    start = owner.get("start")
    return start is None or _process_start(pid) in (None, start)


def _is_stale(folder: Path, now: float) -> bool:
    """Whether the staging directory ``folder`` was left by an export that is no longer running."""
    try:
        owner = json.loads((folder / _OWNER_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        owner = None
    if isinstance(owner, dict) and owner.get("host") == socket.gethostname():
        return not _owner_alive(owner)
    newest = folder.lstat().st_mtime
    for top, dirs, files in os.walk(folder):
        for name in (*dirs, *files):
            with contextlib.suppress(OSError):
                newest = max(newest, os.lstat(os.path.join(top, name)).st_mtime)
    return now - newest >= _STALE_AFTER_S


def _remove_stale_staging(root: Path) -> list[Path]:
    """Remove the staging directories of killed exports from the datasets root ``root``; returns them."""
    removed: list[Path] = []
    if not root.is_dir():
        return removed
    now = time.time()
    for entry in root.iterdir():
        try:
            if (entry.name.startswith(_STAGING_PREFIX) and entry.is_dir() and not entry.is_symlink()
                    and _is_stale(entry, now)):
                shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
        except OSError:
            continue
    return removed


def _make_staging(root: Path) -> Path:
    """A new staging directory under ``root``, marked with this process as its owner."""
    staging = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=root))
    owner = {"host": socket.gethostname(), "pid": os.getpid(), "start": _process_start(os.getpid())}
    (staging / _OWNER_FILE).write_text(json.dumps(owner) + "\n", encoding="utf-8")
    return staging


@contextlib.contextmanager
def _datasets_root(root: Path) -> Iterator[None]:
    """Minari's datasets root set to ``root`` for the block (Minari reads ``MINARI_DATASETS_PATH`` at each
    call); the previous value is restored after it."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _replay(env, record, order: tuple[int, ...], episode_id: int):
    """One Minari EpisodeBuffer: ``order`` replayed through ``env`` from the record's assembly."""
    from minari.data_collector import EpisodeBuffer

    obs, info = env.reset(options={"assembly": record.assembly})
    observations, masks, success = [obs], [info["action_mask"]], [bool(info["is_success"])]
    rewards, terminations, truncations = [], [], []
    for t, action in enumerate(order):
        obs, reward, terminated, truncated, info = env.step(int(action))
        observations.append(obs)
        masks.append(info["action_mask"])
        success.append(bool(info["is_success"]))
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        if (terminated or truncated) and t < len(order) - 1:
            break
    if not success[-1] or len(rewards) != len(order):
        raise DatasetError(f"{record.source}: the expert order {list(order)} does not complete in {env.spec.id} "
                           f"(step {len(rewards)}: {info.get('failure')}); the record's table disagrees with "
                           "this simulator (a dataset of another asp_gym version?)")
    return EpisodeBuffer(
        id=episode_id,
        options={"assembly": record.assembly.to_json()},
        observations={k: np.stack([o[k] for o in observations]) for k in observations[0]},
        actions=np.asarray(order, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminations=np.asarray(terminations, dtype=bool),
        truncations=np.asarray(truncations, dtype=bool),
        infos={"action_mask": np.stack(masks).astype(np.int8), "is_success": np.asarray(success, dtype=bool)},
    )


def export_minari(
    dataset: Dataset | str | os.PathLike,
    dataset_id: str,
    *,
    sequences_per_assembly: int = 1,
    seed: int = 0,
    workspace_features: bool = False,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
    progress: bool = False,
):
    """Write expert episodes of ``dataset`` as the Minari dataset ``dataset_id`` (see the module docstring).

    Everything is checked (the arguments, and that the datasets root is writable and not inside the
    source dataset), and every episode replayed, before anything is written. Staging directories left in
    the root by killed exports are removed (see the module docstring).

    :param dataset: an expert dataset (:class:`~experts.dataset.Dataset`, or its directory); its feasible
        records are exported, in order (infeasible ones have no expert episode).
    :param dataset_id: the Minari id, ``[namespace/]name-v<version>``, e.g. ``asp_gym/expert-v0``; must not
        exist yet in Minari's datasets root (``$MINARI_DATASETS_PATH``, default ``~/.minari/datasets``).
    :param sequences_per_assembly: complete orders replayed per assembly (>= 1), each drawn uniformly over
        all its complete orders (with replacement); episodes of one record are consecutive.
    :param seed: seed of the order sampling (>= 0); the same seed gives the same episodes.
    :param workspace_features: record the env's ``part_workspace`` observation too (the env spec says so).
    :param author: the dataset's author (Minari metadata; None leaves it out).
    :param author_email: the author's contact (Minari metadata; None leaves it out).
    :param code_permalink: link to the code that made the data (Minari metadata; None leaves it out).
    :param description: the dataset's description (None: one generated from the source dataset).
    :param progress: show a progress bar (stderr) while replaying.
    :returns: the written dataset, as ``minari.load_dataset(dataset_id)`` reads it.
    :raises ValueError: for a bad argument, an id that exists already, or Minari not installed.
    :raises OutputPathError: when Minari's datasets root cannot be written or lies inside the source dataset.
    :raises DatasetError: for a missing or corrupt source dataset, one without feasible records, or an
        order that does not complete in the env.
    """
    minari = _import_minari()
    k = _check_int("sequences_per_assembly", sequences_per_assembly, 1)
    seed = _check_int("seed", seed, 0)
    metadata = {"author": author, "author_email": author_email, "code_permalink": code_permalink}
    target = _check_target(dataset, dataset_id, {**metadata, "description": description})
    src = _Source.of(dataset)
    buffers, env = _replay_all(src, k, seed, bool(workspace_features), f"export {dataset_id}", progress)
    text = description if description is not None else _description(src, len(buffers), k, seed)
    _write(minari, dataset_id, target, buffers, env, text, metadata, k)
    return minari.load_dataset(dataset_id)


def _check_target(dataset, dataset_id: Any, strings: dict[str, Any]) -> Path:
    """Check the id, the datasets root (writable, not inside the source) and the metadata strings, and remove
    stale staging directories; returns the path the dataset will have. Nothing is written yet."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage.datasets_root_dir import get_dataset_path

    if not isinstance(dataset_id, str):
        raise ValueError(f"dataset_id={dataset_id!r}: must be a string such as 'asp_gym/expert-v0'")
    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):
        raise ValueError(f"dataset_id={dataset_id!r}: not a Minari dataset id; use [namespace/]name-v<version>, "
                         "e.g. 'asp_gym/expert-v0'") from None
    root = _minari_root()
    src_dir = dataset.path if isinstance(dataset, Dataset) else dataset
    try:
        check_output_dir(root, "Minari datasets root",
                         inputs=[src_dir] if isinstance(src_dir, (str, os.PathLike)) else ())
    except OutputPathError as exc:
        raise OutputPathError(f"{exc} (set MINARI_DATASETS_PATH to another directory)") from None
    _remove_stale_staging(root)
    target = get_dataset_path(dataset_id)
    if target.exists():
        raise ValueError(f"dataset_id={dataset_id!r}: a Minari dataset exists already at {target}; choose another "
                         f"id (or version), or delete it first (minari delete {dataset_id})")
    for name, value in strings.items():
        if value is not None and not isinstance(value, str):
            raise ValueError(f"{name}={value!r}: must be a string, or None")
    return target


@dataclass(frozen=True)
class _Source:
    """The source dataset's feasible records and the env spec that replays them."""

    data: Dataset
    records: list[Record]
    robot: str
    min_parts: int
    max_parts: int

    @property
    def env_id(self) -> str:
        """The env that replays the records: ``AssemblySeq-v0``, or ``AssemblySeq3D-v0`` for a frames3d dataset."""
        return ENV_ID if self.data.level == "flat" else ENV_ID_3D

    def env_kwargs(self) -> dict[str, Any]:
        """The env's level arguments (a frames3d dataset's hold budget)."""
        return {} if self.data.level == "flat" else {"hold_budget": int(self.data.hold_budget)}

    @classmethod
    def of(cls, dataset) -> _Source:
        """Load (if a directory) and check the source dataset.

        :raises DatasetError: for a missing or corrupt dataset, one without feasible records, or records
            with more parts than the manifest allows.
        """
        from asp_gym.assembly import MAX_ASSEMBLY_PARTS

        data = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
        records = [r for r in data if r.feasible]
        if not records:
            raise DatasetError(f"{data.path or 'dataset'}: no feasible record to export (infeasible assemblies "
                               "have no expert episode)")
        robot = _robot_name(data)
        params = (data.manifest or {}).get("params") or {}
        max_parts = int(params.get("max_parts") or max(r.num_parts for r in records))
        min_parts = min(int(params.get("min_parts") or 1), max_parts)
        if max(r.num_parts for r in records) > max_parts or max_parts > MAX_ASSEMBLY_PARTS:
            raise DatasetError(f"{data.path}: records have more parts than the manifest's max_parts={max_parts}")
        return cls(data, records, robot, min_parts, max_parts)


def _replay_all(src: _Source, k: int, seed: int, workspace_features: bool, desc: str, progress: bool):
    """``k`` seeded uniform complete orders of every record, replayed: (EpisodeBuffers, the closed env)."""
    import gymnasium as gym
    from tqdm.auto import tqdm

    import asp_gym  # noqa: F401  (registers the env)

    env = gym.make(src.env_id, min_parts=src.min_parts, max_parts=src.max_parts, robot=src.robot,
                   workspace_features=workspace_features, **src.env_kwargs())
    rng = np.random.default_rng(seed)
    buffers = []
    try:
        for r in tqdm(src.records, desc=desc, unit="asm", disable=not progress):
            for order in r.solution.sample_sequences(rng, k):
                buffers.append(_replay(env, r, order, len(buffers)))
    finally:
        env.close()
    return buffers, env


def _description(src: _Source, num_episodes: int, k: int, seed: int) -> str:
    """The generated description of the Minari dataset."""
    import asp_gym

    source = f"`{src.data.path}`" if src.data.path is not None else "an in-memory expert dataset"
    return (f"Expert episodes of {src.env_id} (asp_gym {asp_gym.__version__}, robot {src.robot}): {num_episodes} "
            f"episodes, {k} uniformly sampled complete order(s) of each of the {len(src.records)} feasible "
            f"assemblies of {source} ({src.min_parts}-{src.max_parts} parts, order seed {seed}). Options hold "
            "each episode's assembly as JSON.")


def _write(minari, dataset_id: str, target: Path, buffers: list, env, description: str,
           metadata: dict[str, str | None], k: int) -> None:
    """Write the dataset into a staging directory of the datasets root, then rename it to ``target``."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage.datasets_root_dir import get_dataset_path

    import asp_gym

    staging = _make_staging(get_dataset_path())
    try:
        with _datasets_root(staging), warnings.catch_warnings():
            # None means "leave it out" here; Minari warns about each missing field
            warnings.filterwarnings("ignore", message=r"`(author|author_email|code_permalink)` is set to None",
                                    category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id, buffers, env=env, eval_env=env.spec, algorithm_name="asp_gym exact expert "
                f"(experts.solve_table), {k} uniform complete order(s) per assembly", description=description,
                requirements=[f"asp-gym=={asp_gym.__version__}"], jpeg_encoding=False, **metadata)
        namespace = parse_dataset_id(dataset_id)[0]
        if namespace is not None:
            from minari.namespace import create_namespace, list_local_namespaces

            if namespace not in list_local_namespaces():
                create_namespace(namespace)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / dataset_id, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def episode_assembly(dataset, episode_id: int) -> Assembly:
    """The assembly of episode ``episode_id`` of a Minari dataset written by :func:`export_minari` (from its
    reset options), to replay it: ``env.reset(options={"assembly": episode_assembly(ds, i)})``.

    :param dataset: a ``minari.MinariDataset``.
    :param episode_id: the episode's id.
    :raises DatasetError: when the episode has no assembly in its options (not written by export_minari).
    """
    from asp_gym.assembly import Assembly

    meta = next(iter(dataset.storage.get_episode_metadata([int(episode_id)])))
    text = (meta.get("options") or {}).get("assembly")
    if not isinstance(text, (str, bytes)):
        raise DatasetError(f"Minari dataset {dataset.id}: episode {episode_id} has no assembly in its options "
                           "(not written by experts.export_minari)")
    return Assembly.from_json(text)
