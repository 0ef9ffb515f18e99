"""Shared plumbing of the benchmarks: arguments, dataset subsets, training, tables, result files.

Every benchmark writes its small result files to ``benchmarks/results/`` (``<name>.json``, ``<name>.md``
and ``<name>_*.png``; committed, so that every figure in the READMEs can be checked against the file it
comes from) and prints the Markdown. Large intermediate outputs (trained models, per-fold caches) go
under ``runs/`` (not committed). ``--results-dir`` redirects the result files (the smoke tests use it).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

THESIS_SEQ_AUC = {5: 0.96, 6: 0.93, 7: 0.97}
"""Thesis Fig. 5.3: complete-sequence mean AUC of the baseline (4-fold CV)."""
THESIS_MANY_TO_ONE_DROP = 0.046
"""Thesis Sec. 5.3.2: many-to-one costs 4.6 AUC points on average."""
THESIS_ONE_TO_MANY_SEQ_AUC = {
    4: {3: 0.93, 5: 0.28, 6: 0.25, 7: 0.25},
    5: {3: 0.83, 4: 0.70, 6: 0.36, 7: 0.24},
    6: {3: 0.73, 4: 0.68, 5: 0.71, 7: 0.24},
}
"""Thesis Table 5.1: complete-sequence AUC, model trained on A_i (rows) tested on A_j."""
THESIS_ONE_TO_MANY_STEP_AUC = {
    4: {3: 0.92, 5: 0.48, 6: 0.41, 7: 0.43},
    5: {3: 0.93, 4: 0.89, 6: 0.78, 7: 0.59},
    6: {3: 0.90, 4: 0.89, 5: 0.93, 7: 0.59},
}
"""Thesis Table 5.1: step-by-step AUC."""


RESULTS_DIR = Path(__file__).resolve().parent / "results"
"""Where the committed result files live."""


def parse_args(cls, argv: Sequence[str] | None, description: str):
    """The benchmark's argument dataclass ``cls`` from the command line (``--field-name``; bools are
    ``--flag/--no-flag``), via the project's one dataclass-to-argparse helper."""
    import argparse

    from asp_gym.cli_args import add_dataclass_arguments, dataclass_from_arguments

    p = argparse.ArgumentParser(description=description)
    add_dataclass_arguments(p, cls)
    args = dataclass_from_arguments(cls, p.parse_args(argv))
    check_output_dirs(args)
    if not getattr(args, "address", None):
        loopback_ray()
    return args


def loopback_ray() -> None:
    """Keep a local Ray cluster that a benchmark starts on the loopback (127.0.0.1): by default Ray binds
    and connects to the machine's own network address. Ray reads this variable when it starts; a
    benchmark's ``main`` calls this (never an import), and not when it joins a cluster with ``--address``."""
    import os

    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def check_output_dirs(args) -> None:
    """Check, before any work, that the result directory (``results_dir``, default :data:`RESULTS_DIR`) and
    the job directory (``out``) of a benchmark's arguments are or can become writable directories; exits
    with one line naming the flag otherwise."""
    from asp_gym.errors import OutputPathError
    from asp_gym.files import check_output_dir

    dirs = [("--results-dir", getattr(args, "results_dir", "") or RESULTS_DIR)] if hasattr(args, "results_dir") else []
    if isinstance(getattr(args, "out", None), str):
        dirs.append(("--out", args.out))
    for flag, path in dirs:
        try:
            check_output_dir(path, f"{flag} directory")
        except OutputPathError as exc:
            raise SystemExit(f"error: {exc}") from None


def setup(threads: int | None) -> None:
    """Torch threads for the run. Nothing is seeded globally: every random step takes an explicit seed."""
    import torch

    if threads is not None:
        torch.set_num_threads(int(threads))


def load_feasible(path: str, max_assemblies: int | None, seed: int, sizes: Iterable[int] | None = None):
    """Feasible records of a dataset, optionally a seeded size-stratified subset of ``max_assemblies``."""
    import experts

    data = experts.load_dataset(path).feasible_only()
    if sizes is not None:
        keep = {int(n) for n in sizes}
        data = data.filter(lambda r: r.num_parts in keep)
    if max_assemblies is not None and max_assemblies < len(data):
        frac = max_assemblies / len(data)
        data, _ = data.split((frac, 1 - frac), seed=seed)
    return data


def balanced(records, size: int, per_class: int, skip: int = 0) -> list:
    """A balanced set of ``size``-part records: the feasible ones, then the infeasible ones, ``per_class``
    of each after skipping the first ``skip`` of each (the feasibility benchmarks' test and validation
    sets; fewer when the records run out)."""
    feas = [r for r in records if r.num_parts == size and r.feasible]
    inf = [r for r in records if r.num_parts == size and not r.feasible]
    return feas[skip:skip + per_class] + inf[skip:skip + per_class]


def train(records, args, network=None, validity=False, **train_changes):
    """``agents.train_bc`` with the benchmark's budget (``args.epochs``, ``seed``, ``patience``, ``threads``,
    ``progress``) on the network ``network`` (a NetworkConfig, or None for ``args.variant``), at the thesis's
    constant learning rate (:meth:`agents.TrainConfig.thesis`, the schedule its figures were measured with)."""
    from agents import TrainConfig, network_config, train_bc

    opts = dict(epochs=args.epochs, seed=args.seed, patience=args.patience, num_threads=args.threads,
                progress=args.progress)
    opts.update(train_changes)
    tc = TrainConfig.thesis(**opts)
    nc = network if network is not None else network_config(args.variant)
    t0 = time.perf_counter()
    pol = train_bc(records, network=nc, train=tc, validity=validity)
    pol.train_info["wall_seconds"] = time.perf_counter() - t0
    return pol


def fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, (float, np.floating)):
        return "-" if np.isnan(x) else f"{x:.{nd}f}"
    return str(x)


def pm(values: Sequence[float | None], nd: int = 3) -> str:
    """``mean ± std`` of the non-missing values (std over folds/repeats)."""
    v = [float(x) for x in values if x is not None and not np.isnan(x)]
    if not v:
        return "-"
    if len(v) == 1:
        return f"{v[0]:.{nd}f}"
    return f"{np.mean(v):.{nd}f} ± {np.std(v):.{nd}f}"


def md_table(headers: Sequence[str], rows: Iterable[Sequence[Any]], align: str = "") -> str:
    """A Markdown table: one ``| a | b |`` line per row, each cell through :func:`fmt` (strings as they
    are, floats with 3 decimals, None as ``-``).

    :param headers: the column headings.
    :param rows: the rows, each a sequence of cells.
    :param align: one letter per column, ``l`` (the default for columns beyond it) or ``r`` for a
        right-aligned column (``---:``).
    """
    marks = [("---:" if a == "r" else "---") for a in align.ljust(len(headers), "l")[: len(headers)]]
    out = ["| " + " | ".join(headers) + " |", "|" + "".join(m + "|" for m in marks)]
    for r in rows:
        out.append("| " + " | ".join(fmt(x) for x in r) + " |")
    return "\n".join(out)


def environment() -> dict[str, Any]:
    """Where a result was computed: versions, threads, the command's argv and the library's code version
    (:func:`benchmarks.code_version.code_version`, the digest the job caches are keyed by)."""
    import torch

    from benchmarks.code_version import code_version

    return {"python": platform.python_version(), "torch": str(torch.__version__), "threads": torch.get_num_threads(),
            "cpu_count": os.cpu_count(), "argv": [script_name(sys.argv[0]), *sys.argv[1:]],
            "code_version": code_version(), "git": git_describe()}


def git_describe() -> str | None:
    """``git describe --always --dirty`` of the checkout the benchmarks run from (a commit a reader can check
    out; ``-dirty`` when the tree had uncommitted changes), or None outside a git checkout."""
    import subprocess

    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).resolve().parent,
                              capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if done.returncode != 0:
        return None
    return done.stdout.strip() or None


def script_name(path: str) -> str:
    """A script's path as a result file records it: ``benchmarks/NAME.py``, never the machine's checkout path."""
    p = Path(path)
    return f"{p.parent.name}/{p.name}" if p.parent.name else p.name


def as_plain(obj: Any) -> Any:
    """JSON round trip (int keys become strings), so fresh and stored results look the same."""
    from agents.metrics import as_jsonable

    return json.loads(json.dumps(as_jsonable(obj)))


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically (:func:`asp_gym.files.atomic_write`)."""
    from asp_gym.files import atomic_write

    return atomic_write(path, json.dumps(as_plain(obj), indent=1).encode("utf-8"))


def read_json(path: str | Path) -> Any | None:
    """The JSON in ``path``, or None when the file does not exist (a corrupt file raises, naming it)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SystemExit(f"{path}: not valid JSON ({e}); delete it to recompute") from None


def job_key(key: dict) -> dict:
    """A job's cache key as stored: ``key`` with the library's code version
    (:func:`benchmarks.code_version.code_version`), JSON-plain, so a result of older code is not reused."""
    from benchmarks.code_version import code_version

    return as_plain({**key, "code": code_version()})


def cached_job(args, name: str, key: dict, fn) -> Any | None:
    """Result of job ``name`` of a benchmark: reused from ``<args.out>/jobs/<name>.json`` when it was stored
    with the same ``key`` (and the same library code, :func:`job_key`), else computed by ``fn()`` and stored
    atomically.

    ``args.only`` (comma list of job names; empty = all) and ``args.report_only`` select what this process
    computes, so two single-threaded processes can share a benchmark's jobs on 2 cores; a job that is
    neither stored nor selected gives None.
    """
    path = Path(args.out) / "jobs" / f"{name}.json"
    plain_key = job_key(key)
    stored = read_json(path)
    if stored is not None and stored.get("key") == plain_key:
        print(f"{name}: reusing {path}", flush=True)
        return stored["result"]
    selected = [x.strip() for x in getattr(args, "only", "").split(",") if x.strip()]
    if getattr(args, "report_only", False) or (selected and name not in selected):
        return None
    result = as_plain(fn())
    write_json_atomic(path, {"key": plain_key, "result": result})
    return result


def portable(value: Any) -> Any:
    """``value`` with the user's home directory written ``~`` in every string (nested dicts, lists and tuples
    too), so a result file records ``~/.cache/...`` and not one machine's ``/root/.cache/...``."""
    home = str(Path.home()).rstrip("/")
    if isinstance(value, str):
        return value.replace(home + "/", "~/") if home else value
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(portable(v) for v in value)
    return value


def write_outputs(name: str, args, results: dict[str, Any], markdown: str,
                  figures: dict[str, Any] | None = None, command: str | None = None) -> Path:
    """Write ``<name>.json`` / ``<name>.md`` / ``<name>_<figure>.png`` into ``args.results_dir`` (default
    :data:`RESULTS_DIR`), atomically; print the Markdown."""
    from agents.metrics import as_jsonable
    from asp_gym.files import atomic_path, atomic_write

    out = Path(getattr(args, "results_dir", "") or RESULTS_DIR)
    out.mkdir(parents=True, exist_ok=True)
    command = portable(command)
    payload = {"benchmark": name, "command": command, "args": portable(asdict(args)),
               "environment": portable(environment()), **results}
    atomic_write(out / f"{name}.json", (json.dumps(as_jsonable(payload), indent=1) + "\n").encode("utf-8"))
    head = f"<!-- written by {command or name}; do not edit by hand -->\n\nCommand: `{command}`\n\n"
    atomic_write(out / f"{name}.md", (head + markdown.rstrip() + "\n").encode("utf-8"))
    for fig_name, fig in (figures or {}).items():
        path = out / f"{name}_{fig_name}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=100, bbox_inches="tight")
    print(markdown)
    print(f"\nwrote {out / (name + '.json')}, {out / (name + '.md')}"
          + (f" and {len(figures)} PNG(s)" if figures else ""))
    return out


def run_benchmark(module: str, cls, argv: Sequence[str] | None, description: str,
                  run: Callable[[Any], Any], report: Callable[[Any, Any], tuple[str, dict | None] | None]) -> Any:
    """A benchmark's ``main``: parse its arguments, run it, and write its result files.

    The result files are named after the module's last component, with the suffix ``--name`` gives (or
    ``quick`` for a ``--quick`` run; :func:`result_name`); their command is :func:`command_line`.

    :param module: the benchmark's module, e.g. ``"benchmarks.env_throughput"``.
    :param cls: its argument dataclass (:func:`parse_args`).
    :param argv: the command line (None: ``sys.argv[1:]``).
    :param description: the ``--help`` description.
    :param run: the arguments -> the result (a JSON-able dict).
    :param report: (arguments, result) -> (Markdown, figures by file suffix or None), or None when there
        is nothing to report (it says why; nothing is written).
    :returns: the result.
    """
    args = parse_args(cls, argv, description)
    res = run(args)
    out = report(args, res)
    if out is not None:
        suffix = getattr(args, "name", "") or ("quick" if getattr(args, "quick", False) else "")
        write_outputs(result_name(module.rsplit(".", 1)[-1], suffix), args, res, out[0], out[1],
                      command_line(module, argv))
    return res


def command_line(module: str, argv: Sequence[str] | None) -> str:
    """The command that produced a result, ``.venv/bin/python -m <module> <args>`` (``module`` such as
    ``"benchmarks.feasibility"``). Left out: ``--results-dir`` (it says where, not what), and ``--report-only`` /
    ``--only JOBS`` (how the jobs were shared between processes and assembled from their cache; the result
    file's ``args`` still record them), so the command is the one that computes every job."""
    args = list(sys.argv[1:] if argv is None else argv)
    keep, skip = [], False
    for a in args:
        if skip:
            skip = False
            continue
        if a in ("--results-dir", "--only"):
            skip = True
            continue
        if a == "--report-only" or a.startswith(("--results-dir=", "--only=")):
            continue
        keep.append(a)
    return " ".join([".venv/bin/python", "-m", module, *keep])


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def result_name(base: str, suffix: str = "") -> str:
    """The result files' name: ``base`` (the script's name), or ``base_<suffix>`` for another configuration
    committed next to it (``--name``); ``suffix`` may hold letters, digits, ``-`` and ``_``."""
    import re

    suffix = suffix.strip()
    if not suffix:
        return base
    if not re.fullmatch(r"[A-Za-z0-9_-]+", suffix):
        raise SystemExit(f"--name {suffix!r}: use letters, digits, '-' and '_' only (it names result files)")
    return f"{base}_{suffix}"


def downsample_curve(curve, max_points: int = 200, nd: int = 4) -> list[list[float]]:
    """``[precision, recall]`` of a PR curve at most ``max_points`` points long (evenly spaced along the
    curve, first and last kept), rounded to ``nd`` decimals: small enough for a committed result file."""
    prec, rec = (list(curve[0]), list(curve[1])) if curve is not None and len(curve) == 2 else ([], [])
    if len(prec) > max_points:
        keep = np.unique(np.linspace(0, len(prec) - 1, max_points).round().astype(int))
        prec, rec = [prec[i] for i in keep], [rec[i] for i in keep]
    return [[round(float(x), nd) for x in prec], [round(float(x), nd) for x in rec]]


def is_perfect(values: Iterable[float | None], nd: int = 3) -> bool:
    """Whether every non-missing value prints as 1 at ``nd`` decimals (AUC 1.000, replay 1.000)."""
    v = [float(x) for x in values if x is not None and not np.isnan(x)]
    return bool(v) and all(round(x, nd) >= 1.0 for x in v)


def why_perfect(kind: str) -> str:
    """Why a perfect result of a planner of kind ``kind`` is easy here (one sentence for the Markdown):
    ``"validity"`` (a learned validity model plans), ``"table"`` (pruned by the simulator's own table)
    or ``"network"`` (the network alone)."""
    pairwise = ("validity in this simulator is pairwise and state-independent by construction (a fixed "
                "descent per grasp variant: reachable or not, blocked or not by each other part), and a "
                "complete sequence is an expert sequence exactly when every step is valid")
    if kind == "validity":
        return (f"Why this is easy: {pairwise}; the learned validity model is given the grasp set and "
                "composes those per-part and per-pair facts exactly, so up to its per-fact error it "
                "retrieves exactly the expert sequences.")
    if kind == "table":
        return ("Why this is easy: pruned with the simulator's own validity table, every retrieved sequence "
                "is executable by construction; replay can fail only when no sequence is found.")
    if kind == "network":
        return (f"Why this is easy: {pairwise}, so a network that sees which parts are placed has only those "
                "pairwise facts to learn.")
    raise ValueError(f"why_perfect: unknown kind {kind!r}")


def perfect_mark(*values: Iterable[float | None] | float | None) -> str:
    """``" †"`` when any of ``values`` (numbers or lists of per-fold numbers) is perfect (:func:`is_perfect`),
    else ``""``: appended to a table cell, with :func:`perfect_footnote` under the table."""
    for v in values:
        seq = v if isinstance(v, (list, tuple)) else [v]
        if is_perfect(seq):
            return " †"
    return ""


def perfect_footnote(kind: str) -> str:
    """The line under a table whose cells :func:`perfect_mark` marked: why those results are easy."""
    return f"† perfect (prints as 1.000). {why_perfect(kind)}"
