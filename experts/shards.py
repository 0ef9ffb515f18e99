"""One shard of an expert dataset: generate its assemblies, label them with the exact expert and write the
gzip JSON Lines file (shared by the process backend of :mod:`experts.generate` and the Ray backend of
:mod:`experts.ray_backend`). A shard is a pure function of its :class:`ShardTask`."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from asp_gym.files import atomic_write
from experts.errors import DatasetError
from experts.levels import draw, new_checker, new_generator, table_of
from experts.records import record_to_json
from experts.search import solve_table

__all__ = ["ShardTask", "make_shard", "shard_name", "write_shard_file"]


@dataclass(frozen=True)
class ShardTask:
    """One shard of a dataset generation: everything :func:`make_shard` needs (picklable)."""

    index: int
    start: int
    num_records: int
    num_infeasible: int | None  # None: keep every draw (natural mix)
    seed: int
    sizes: tuple[int, ...]
    size_weights: tuple[float, ...]
    generator: dict[str, Any]
    robot: Any  # RobotSpec (picklable)
    max_draws: int
    out_dir: str
    level: str = "flat"
    hold_budget: int = 1


def shard_name(i: int) -> str:
    """The file name of shard ``i``."""
    return f"shard-{i:05d}.jsonl.gz"


def write_shard_file(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and fsynced (:func:`asp_gym.files.atomic_write`): an
    interrupted write leaves no partial file (and a killed run's temporary ``.<name>.*.tmp`` files are
    removed when generation resumes)."""
    atomic_write(path, data, fsync=True)


def make_shard(task: ShardTask) -> dict[str, Any]:
    """Generate, label and write one shard; returns its manifest entry. A pure function of the task."""
    rng = np.random.default_rng(np.random.SeedSequence([task.seed, task.index]))
    gen = new_generator(task.level, task.generator, task.robot)  # the flat robot matters in mode='feasible'
    checker = new_checker(task.level, task.robot)  # fresh per shard: nothing carries over between shards
    sizes, p = np.asarray(task.sizes), np.asarray(task.size_weights)
    if task.num_infeasible is None:
        quota = None
    else:
        quota = {True: task.num_records - task.num_infeasible, False: task.num_infeasible}
    kept: list[dict[str, Any]] = []
    drawn: dict[int, list[int]] = {int(n): [0, 0] for n in sizes}
    by_kind: dict[str, list[int]] = {}  # frames3d: [feasible, infeasible] draws per construction kind
    draws = 0
    while len(kept) < task.num_records:
        if draws >= task.max_draws:
            nat = sum(v[1] for v in drawn.values()) / max(draws, 1)
            need_f = quota[True] if quota else 0
            need_i = quota[False] if quota else 0
            have_f = sum(r["feasible"] for r in kept)
            raise DatasetError(
                f"shard {task.index}: after {draws} draws only {have_f}/{need_f} feasible and "
                f"{len(kept) - have_f}/{need_i} infeasible assemblies were found; {nat:.1%} of natural "
                f"{min(task.sizes)}-{max(task.sizes)}-part assemblies are infeasible, so this "
                "infeasible_fraction is out of reach (change it or the size mix, or raise max_draws_per_record)"
            )
        n = int(sizes[rng.choice(sizes.size, p=p)])
        assembly, kind = draw(gen, task.level, n, rng)
        table = table_of(checker, assembly, task.hold_budget)
        sol = solve_table(table)
        draws += 1
        drawn[n][0 if sol.feasible else 1] += 1
        if kind is not None:
            by_kind.setdefault(kind, [0, 0])[0 if sol.feasible else 1] += 1
        if quota is not None:
            if quota[sol.feasible] == 0:
                continue
            quota[sol.feasible] -= 1
        kept.append(record_to_json(task.start + len(kept), assembly, table, sol, kind=kind))
    text = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in kept)
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", compresslevel=6, fileobj=buf, mtime=0) as gz:
        gz.write(text.encode("utf-8"))
    data = buf.getvalue()
    name = shard_name(task.index)
    write_shard_file(Path(task.out_dir) / name, data)
    nf = sum(r["feasible"] for r in kept)
    entry = {
        "index": task.index,
        "file": name,
        "num_records": len(kept),
        "num_feasible": nf,
        "num_infeasible": len(kept) - nf,
        "draws": draws,
        "drawn_by_size": {str(k): v for k, v in sorted(drawn.items())},
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    if task.level != "flat":
        entry["drawn_by_kind"] = dict(sorted(by_kind.items()))
    return entry
