"""Shared plumbing of the agents benchmarks: dataset subsets, training, tables, output files.

Every benchmark writes ``runs/<name>/results.json``, ``runs/<name>/results.md`` and PNG plots, and prints
the Markdown table.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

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


def parse_args(cls, argv: Sequence[str] | None, description: str):
    """argparse over the fields of dataclass ``cls`` (``--field-name``; bools become flags)."""
    import argparse

    p = argparse.ArgumentParser(description=description)
    for f in fields(cls):
        name = "--" + f.name.replace("_", "-")
        default = f.default
        helptext = f.metadata.get("help", "") if f.metadata else ""
        if f.type in ("bool", bool):
            p.add_argument(name, action=argparse.BooleanOptionalAction, default=default, help=helptext)
        elif f.type in ("tuple[int, ...]", "list[int]"):
            p.add_argument(name, type=int, nargs="+", default=list(default), help=helptext)
        elif f.type in ("int | None",):
            p.add_argument(name, type=_opt(int), default=default, help=helptext)
        elif f.type in ("float | None",):
            p.add_argument(name, type=_opt(float), default=default, help=helptext)
        elif f.type in ("int", int):
            p.add_argument(name, type=int, default=default, help=helptext)
        elif f.type in ("float", float):
            p.add_argument(name, type=float, default=default, help=helptext)
        else:
            p.add_argument(name, type=str, default=default, help=helptext)
    ns = p.parse_args(argv)
    kw = {f.name: getattr(ns, f.name) for f in fields(cls)}
    for f in fields(cls):
        if f.type in ("tuple[int, ...]",):
            kw[f.name] = tuple(kw[f.name])
    return cls(**kw)


def _opt(t):
    def conv(s: str):
        return None if s.lower() in ("none", "null", "") else t(s)

    return conv


def setup(seed: int, threads: int | None) -> None:
    """Explicit seeding block: numpy/torch global seeds (the libraries' own code uses explicit seeds too)."""
    import torch

    np.random.seed(seed)
    torch.manual_seed(seed)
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


def train(records, args, **overrides):
    """``agents.train_bc`` with the benchmark's budget fields (epochs, seed, variant, ...)."""
    from agents.train import train_bc

    opts = dict(epochs=args.epochs, seed=args.seed, variant=args.variant, progress=args.progress,
                num_threads=args.threads, patience=args.patience)
    for name in ("lr_schedule", "negatives"):  # optional benchmark fields
        if getattr(args, name, None) is not None:
            opts[name] = getattr(args, name)
    opts.update(overrides)
    t0 = time.perf_counter()
    pol = train_bc(records, **opts)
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


def md_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        out.append("| " + " | ".join(fmt(x) for x in r) + " |")
    return "\n".join(out)


def environment() -> dict[str, Any]:
    import torch

    return {"python": platform.python_version(), "torch": str(torch.__version__), "threads": torch.get_num_threads(),
            "cpu_count": os.cpu_count(), "argv": sys.argv}


def as_plain(obj: Any) -> Any:
    """JSON round trip (int keys become strings), so fresh and stored results look the same."""
    from agents.metrics import as_jsonable

    return json.loads(json.dumps(as_jsonable(obj)))


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as JSON to ``path`` via a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(as_plain(obj), indent=1))
    os.replace(tmp, path)
    return path


def read_json(path: str | Path) -> Any | None:
    """The JSON in ``path``, or None when the file does not exist (a corrupt file raises, naming it)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SystemExit(f"{path}: not valid JSON ({e}); delete it to recompute") from None


def cached_job(args, name: str, key: dict, fn) -> Any | None:
    """Result of job ``name`` of a benchmark: reused from ``<args.out>/jobs/<name>.json`` when it was stored
    with the same ``key``, else computed by ``fn()`` and stored atomically.

    ``args.only`` (comma list of job names; empty = all) and ``args.report_only`` select what this process
    computes, so two single-threaded processes can share a benchmark's jobs on 2 cores; a job that is
    neither stored nor selected gives None.
    """
    path = Path(args.out) / "jobs" / f"{name}.json"
    plain_key = as_plain(key)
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


def write_outputs(out_dir: str | Path, args, results: dict[str, Any], markdown: str,
                  figures: dict[str, Any] | None = None, command: str | None = None) -> Path:
    """Write results.json / results.md / PNGs into ``out_dir``; print the Markdown."""
    from agents.metrics import as_jsonable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"args": asdict(args), "environment": environment(), "command": command, **results}
    (out / "results.json").write_text(json.dumps(as_jsonable(payload), indent=2))
    head = f"Command: `{command}`\n\n" if command else ""
    (out / "results.md").write_text(head + markdown + "\n")
    for name, fig in (figures or {}).items():
        fig.savefig(out / name, dpi=110, bbox_inches="tight")
    print(markdown)
    print(f"\nwrote {out / 'results.json'}, {out / 'results.md'}" + (f" and {len(figures)} PNG(s)" if figures else ""))
    return out


def command_line(script: str, argv: Sequence[str] | None) -> str:
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join([".venv/bin/python", script, *args])


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot
