"""The Markdown of a benchmark is a function of its result: each report below, fed the committed result
file, gives the committed Markdown byte for byte (so a change of a report's tables shows here, without
rerunning the benchmark)."""

from __future__ import annotations

import importlib
import json
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"


def _args(module, stored: dict):
    """The module's ``Args`` with the stored arguments (JSON lists back to tuples)."""
    names = {f.name for f in fields(module.Args)}
    return module.Args(**{k: tuple(v) if isinstance(v, list) else v for k, v in stored["args"].items() if k in names})


def _markdown(script: str, stored: dict) -> str:
    module = importlib.import_module(f"benchmarks.{script}")
    if script in ("env_throughput", "episode_throughput"):
        return module.to_markdown(stored)
    out = module.report(stored) if script in ("expert_throughput", "explain_agreement") else \
        module.report(_args(module, stored), stored)
    if isinstance(out, tuple):  # (Markdown, figures)
        import matplotlib.pyplot as plt

        md, figures = out
        for fig in figures.values():
            plt.close(fig)
        return md
    return out


@pytest.mark.parametrize("name", ["env_throughput", "episode_throughput", "expert_throughput", "explain_agreement",
                                  "generation_backends", "bc_vs_rl", "bc_vs_rl_long", "ablations"])
def test_report_of_the_committed_result_is_the_committed_markdown(name, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    stored = json.loads((RESULTS / f"{name}.json").read_text())
    committed = (RESULTS / f"{name}.md").read_text()
    head = f"<!-- written by {stored['command']}; do not edit by hand -->\n\nCommand: `{stored['command']}`\n\n"
    assert committed.startswith(head)
    md = _markdown(name.removesuffix("_long"), stored)
    assert committed == head + md.rstrip() + "\n"
