"""One call that scores any policy on a benchmark suite: :func:`benchmark` (``agents.benchmark``).

::

    import agents
    res = agents.benchmark(FirstValidPart(), "flat-v0", splits=("test", "test-large"))
    print(res.markdown()); open("bench.json", "w").write(res.to_json())
    agents.benchmark(train_fn, splits=("test",), seeds=(0, 1, 2))   # a trainer f(train, val, seed=...)

What is scored, and in which modes, is described in :mod:`agents.benchmark_agents` and
:mod:`agents.benchmark_scoring`; the options are :class:`~agents.benchmark_config.BenchmarkConfig`.
(This module is not called ``agents.benchmark``: that name is the function, and a submodule of the same
name would replace it on the package once imported.)
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from agents.benchmark_config import BenchmarkConfig
from agents.benchmark_result import BenchmarkResult
from agents.benchmark_scoring import over_seeds, score_control, score_policy
from asp_gym.overrides import with_changes

__all__ = ["benchmark", "policy_kind", "POLICY_KINDS"]

POLICY_KINDS = ("policy", "factory", "trainer")
"""What :func:`benchmark` accepts: an object with ``act(obs, info)``; a factory ``f() -> policy``; a
trainer ``f(train_records, val_records[, seed=...]) -> policy``."""


def policy_kind(obj: Any) -> str:
    """Which of :data:`POLICY_KINDS` ``obj`` is (a class is a factory); ValueError for anything else."""
    if not isinstance(obj, type) and callable(getattr(obj, "act", None)):
        return "policy"
    if not callable(obj):
        raise ValueError(f"agents.benchmark: {type(obj).__name__} is not a policy (no act(obs, info) method), a "
                         "factory f() -> policy or a trainer f(train_records, val_records) -> policy")
    try:
        params = inspect.signature(obj).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature: called like a factory
        return "factory"
    required = [p for p in params if p.default is p.empty
                and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if not required:
        return "factory"
    if len(required) == 2:
        return "trainer"
    raise ValueError(f"agents.benchmark: {getattr(obj, '__name__', obj)!r} takes {len(required)} required "
                     "arguments; a factory takes none, a trainer two (train_records, val_records)")


def _takes_seed(fn: Callable) -> bool:
    params = inspect.signature(fn).parameters
    return "seed" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _suite_loader(load: Callable | None) -> Callable:
    if load is not None:
        return load
    from experts import load_suite

    return load_suite


def _records_of(splits: Sequence[str], need: Sequence[str], suite, records, load: Callable | None,
                progress: bool) -> tuple[dict[str, Sequence], str]:
    """The records of every split in ``need`` and a description of where they came from."""
    if records is None:
        loader = _suite_loader(load)
        return {s: loader(suite, s, progress=progress) for s in need}, f"suite {suite}"
    source = f"dataset {os.fspath(records)}" if isinstance(records, (str, os.PathLike)) else "records"
    records = _load_path(records)
    if not isinstance(records, Mapping):
        if len(splits) != 1 or len(need) != 1:
            raise ValueError(f"agents.benchmark: {source} is one split, but {list(need)} are needed; pass "
                             "records={'train': ..., 'val': ..., 'test': ...} or a suite name")
        records = {splits[0]: records}
    missing = [s for s in need if s not in records]
    if missing:
        raise ValueError(f"agents.benchmark: the records have no split {missing}; they have {sorted(records)}")
    return {s: _load_path(records[s]) for s in need}, source


def _policies(obj: Any, kind: str, data: Mapping[str, Sequence], seeds: Sequence[int]) -> list[tuple[int | None, Any]]:
    """``[(training seed or None, policy)]``: one policy, or one trained per seed."""
    if kind == "policy":
        return [(None, obj)]
    if kind == "factory":
        return [(None, obj())]
    if not _takes_seed(obj):
        return [(None, obj(data["train"], data["val"]))]
    return [(s, obj(data["train"], data["val"], seed=s)) for s in seeds]


def _agent_name(config: BenchmarkConfig, obj: Any, policy: Any) -> str:
    if config.name is not None:
        return config.name
    name = getattr(policy, "name", None)
    if isinstance(name, str) and name:
        return name
    return getattr(obj, "__name__", None) or type(policy).__name__


def benchmark(policy_or_factory: Any, suite: str | os.PathLike = "flat-v0", splits: Sequence[str] = ("test",), *,
              config: BenchmarkConfig | None = None, records=None, load: Callable | None = None,
              **changes) -> BenchmarkResult:
    """Score a policy on a suite's splits: greedy, model-only search, oracle search (PRIVILEGED) and the
    masked-random + oracle search control, with 95% intervals.

    :param policy_or_factory: an object with ``act(obs, info)``; a factory ``f() -> policy`` (a class
        too); or a trainer ``f(train_records, val_records) -> policy``, called once per training seed
        (``config.seeds``) with ``seed=`` when it accepts one. Model-only and oracle search need the
        policy's probabilities (a :class:`~agents.BCPolicy`, or ``probabilities(obs, states, masks)``);
        without them those rows are n/a with the reason.
    :param suite: the suite's name (or spec file), loaded with ``load(suite, split, progress=...)`` (the
        trainer's ``train`` and ``val`` too).
    :param splits: the splits to score.
    :param config: the options (default :class:`~agents.benchmark_config.BenchmarkConfig`); ``changes``
        replace its fields (``seeds=(0, 1, 2)``, ``max_assemblies=100``, ``search={"time_budget_s": 1.0}``) by
        :func:`asp_gym.overrides.with_changes`; an unknown name is refused in one line.
    :param records: instead of a suite: a dataset directory or a sequence of records (the one split of
        ``splits``), or a mapping from split names to either (with ``train`` and ``val`` for a trainer).
    :param load: the suite loader (default :func:`experts.load_suite`; e.g.
        ``functools.partial(experts.load_suite, root=...)`` for another cache).
    :returns: a :class:`~agents.benchmark_result.BenchmarkResult` (``.rows``, ``.to_json()``,
        ``.markdown()``).
    """
    cfg = with_changes(config or BenchmarkConfig(), changes, where="agents.benchmark")
    if isinstance(splits, str) or not splits:
        raise ValueError(f"agents.benchmark: splits={splits!r}: give a sequence of split names, e.g. ('test',)")
    splits = tuple(splits)
    kind = policy_kind(policy_or_factory)
    need = (*(s for s in ("train", "val") if kind == "trainer" and s not in splits), *splits)
    data, source = _records_of(splits, need, suite, records, load, cfg.progress)
    runs = _policies(policy_or_factory, kind, data, cfg.seeds)
    name = _agent_name(cfg, policy_or_factory, runs[0][1])
    rows, sizes = [], {}
    for split in splits:
        recs = data[split] if cfg.max_assemblies is None else data[split][: cfg.max_assemblies]
        sizes[split] = len(recs)
        per_run = [score_policy(policy, recs, split, name, cfg) for _, policy in runs]
        rows += over_seeds(per_run, [s for s, _ in runs]) if len(runs) > 1 else per_run[0]
        if cfg.control:
            rows.append(score_control(recs, split, cfg))
    meta = {"agent": name, "kind": kind, "source": source, "splits": list(splits), "num_assemblies": sizes,
            "seeds": [s for s, _ in runs if s is not None], "config": cfg.to_dict()}
    return BenchmarkResult(tuple(rows), meta)


def _load_path(records):
    """A dataset directory's records, or ``records`` as they are."""
    if isinstance(records, (str, os.PathLike)):
        import experts

        return experts.load_dataset(records)
    return records
