"""The reports of benchmarks/feasibility.py (feasibility_report.py), feasibility_binary.py and
sequence_prediction.py (sequence_prediction_report.py): the Markdown of each committed result, rebuilt from
its result file alone, is the committed Markdown byte for byte (test_benchmarks_reports.py does the same for
the other scripts)."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"


def committed(name: str) -> tuple[dict, str, str]:
    """The stored result, the committed Markdown and the header ``write_outputs`` puts above the report."""
    stored = json.loads((RESULTS / f"{name}.json").read_text())
    head = f"<!-- written by {stored['command']}; do not edit by hand -->\n\nCommand: `{stored['command']}`\n\n"
    return stored, (RESULTS / f"{name}.md").read_text(), head


def stored_args(cls, stored: dict):
    """``cls`` (a script's ``Args``) with the stored arguments (JSON lists back to tuples)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in stored["args"].items() if k in names})


def test_the_committed_feasibility_markdown_is_rebuilt_from_its_result(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import feasibility, feasibility_report

    stored, md, head = committed("feasibility")
    assert "scores" not in json.dumps(stored["by_train_size"])  # the per-assembly scores stay in the job caches
    rebuilt = feasibility_report.markdown(stored, stored_args(feasibility.Args, stored))
    assert md == head + rebuilt.rstrip() + "\n"


def test_the_committed_feasibility_binary_markdown_is_rebuilt_from_its_result(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import feasibility_binary

    stored, md, head = committed("feasibility_binary")
    assert md == head + feasibility_binary.markdown(stored, stored_args(feasibility_binary.Args, stored)).rstrip() + "\n"


@pytest.mark.parametrize("name", ["sequence_prediction", "sequence_prediction_thesis"])
def test_the_committed_sequence_prediction_markdown_is_rebuilt_from_its_result(name, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import sequence_prediction, sequence_prediction_report

    stored, md, head = committed(name)
    rebuilt = sequence_prediction_report.markdown(stored_args(sequence_prediction.Args, stored), stored)
    assert md == head + rebuilt.rstrip() + "\n"
