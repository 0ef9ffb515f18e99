"""experts: the exact assembly-sequence expert and its datasets.

* :mod:`experts.search` -- :func:`solve` / :func:`solve_table` -> :class:`Solution`: exact search over the
  placement states of an assembly (feasibility, expert actions of every state, exact order counts, lazy
  enumeration, uniform sampling, failure states); :func:`solve` reuses one MuJoCo checker per robot
  and process (:mod:`experts.checker_cache`);
* :mod:`experts.brute_force` -- :func:`brute_force_replay` / :func:`brute_force_sequences`: reference
  answers from replaying all N! orders (for tests and benchmarks);
* :mod:`experts.explain` -- :func:`explain_infeasible` -> :class:`InfeasibilityExplanation`: why an
  assembly is infeasible (its kind, the largest placeable set, a reason per part left over);
* :mod:`experts.policy` -- :class:`ExpertPolicy`: the expert acting in ``AssemblySeq-v0`` or ``AssemblySeq3D-v0``;
* :mod:`experts.dataset` -- :func:`load_dataset` -> :class:`Dataset` of :class:`Record` s (filters,
  seeded splits, k-fold, :attr:`Dataset.robot`); the on-disk format in :mod:`experts.dataset_format`, read by
  :mod:`experts.manifest`, :mod:`experts.shard_reader`, :mod:`experts.records` and
  :mod:`experts.table_codec`; :class:`DatasetError` in :mod:`experts.errors`;
* :mod:`experts.generate` -- :func:`generate_dataset` with a :class:`GenerationConfig` ->
  :class:`GenerationResult`: expert-labelled datasets in atomic, resumable shards (the config in
  :mod:`experts.generation_config`, argument checks in :mod:`experts.generation_plan`, the directory lock
  in :mod:`experts.generation_lock`, SIGINT/SIGTERM in :mod:`experts.generation_signals`, one shard in
  :mod:`experts.shards`);
* :mod:`experts.ray_backend` -- the Ray backend of :func:`generate_dataset` (``backend="ray"``);
* :mod:`experts.minari_export` -- :func:`export_minari`: expert episodes as a Minari dataset
  (``asp-gym export-minari``, :mod:`experts.minari_cli`);
* :mod:`experts.stats` -- :func:`compute_stats` / :func:`write_card`: the dataset card (Markdown + the
  thesis's Fig. 5.2 plots);
* :mod:`experts.suites` -- :func:`load_suite`: named, versioned benchmark suites (``flat-v0``), generated
  on first use into a cache and checked against committed content hashes (specs in
  :mod:`experts.suite_specs`, hashes in :mod:`experts.suite_hash`, cards in :mod:`experts.suite_card`,
  ``asp-gym suite`` in :mod:`experts.suites_cli`);
* :mod:`experts.cli` -- the ``asp-gym generate`` and ``asp-gym dataset-stats`` commands;
  :mod:`experts.explain_cli` -- ``asp-gym explain``.

Both levels go through the same functions: :func:`solve`, :func:`explain_infeasible`, :class:`ExpertPolicy`, the
records and :func:`generate_dataset` (``GenerationConfig(level="frames3d", hold_budget=1)``) read the level off
the assembly or the config and pick the level's generator and checker in :mod:`experts.levels`; the frames3d
table's JSON is :mod:`experts.frames_codec`, its extra explanation kinds :mod:`experts.explain_frames`.

Only the pure core of ``asp_gym`` is imported here; MuJoCo loads when a validity table is computed, a
:class:`GenerationConfig` is checked or :attr:`Dataset.robot` is read.
"""

from __future__ import annotations

from experts.brute_force import brute_force_replay, brute_force_sequences
from experts.dataset import Dataset, load_dataset
from experts.dataset_format import FORMAT_NAME, FORMAT_VERSION
from experts.errors import DatasetError, DatasetLockedError
from experts.explain import (
    InfeasibilityExplanation,
    InfeasibilityKind,
    explain_infeasible,
    infeasibility_kinds,
)
from experts.generate import GenerationConfig, GenerationInterrupted, GenerationResult, generate_dataset
from experts.minari_export import episode_assembly, export_minari
from experts.policy import ExpertPolicy
from experts.records import Record
from experts.search import Solution, solve, solve_table
from experts.stats import compute_stats, write_card
from experts.suite_specs import Suite, SuiteSplit, get_suite, suite_names
from experts.suites import export_suite_minari, load_suite

__all__ = [
    "Solution",
    "solve",
    "solve_table",
    "brute_force_sequences",
    "brute_force_replay",
    "explain_infeasible",
    "infeasibility_kinds",
    "InfeasibilityExplanation",
    "InfeasibilityKind",
    "ExpertPolicy",
    "Dataset",
    "Record",
    "DatasetError",
    "DatasetLockedError",
    "load_dataset",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GenerationConfig",
    "GenerationResult",
    "GenerationInterrupted",
    "generate_dataset",
    "export_minari",
    "episode_assembly",
    "compute_stats",
    "write_card",
    "load_suite",
    "export_suite_minari",
    "get_suite",
    "suite_names",
    "Suite",
    "SuiteSplit",
]
