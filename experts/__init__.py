"""experts: the exact assembly-sequence expert and its datasets.

* :mod:`experts.search` -- :func:`solve` / :func:`solve_table` -> :class:`Solution`: exact search over the
  placement states of an assembly (feasibility, expert actions of every state, exact order counts, lazy
  enumeration, uniform sampling, failure states);
* :mod:`experts.policy` -- :class:`ExpertPolicy`: the expert acting in ``AssemblySeq-v0``;
* :mod:`experts.dataset` -- the on-disk dataset format, :func:`load_dataset` -> :class:`Dataset` of
  :class:`Record` s (filters, seeded splits, k-fold, :attr:`Dataset.robot`), :class:`DatasetError`;
* :mod:`experts.generate` -- :func:`generate_dataset` with a :class:`GenerationConfig` ->
  :class:`GenerationResult`: expert-labelled datasets in atomic, resumable shards;
* :mod:`experts.stats` -- :func:`compute_stats` / :func:`write_card`: the dataset card (Markdown + the
  thesis's Fig. 5.2 plots);
* :mod:`experts.cli` -- the ``asp-gym generate`` and ``asp-gym dataset-stats`` commands.

Only the pure core of ``asp_gym`` is imported here; MuJoCo loads when a validity table is computed, a
:class:`GenerationConfig` is checked or :attr:`Dataset.robot` is read.
"""

from __future__ import annotations

from experts.dataset import FORMAT_NAME, FORMAT_VERSION, Dataset, DatasetError, Record, load_dataset
from experts.generate import GenerationConfig, GenerationResult, generate_dataset
from experts.policy import ExpertPolicy
from experts.search import Solution, brute_force_sequences, solve, solve_table
from experts.stats import compute_stats, write_card

__all__ = [
    "Solution",
    "solve",
    "solve_table",
    "brute_force_sequences",
    "ExpertPolicy",
    "Dataset",
    "Record",
    "DatasetError",
    "load_dataset",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GenerationConfig",
    "GenerationResult",
    "generate_dataset",
    "compute_stats",
    "write_card",
]
