"""benchmarks/plan_threads.py: every measurement plans fresh assemblies with the thread setting it names, and the
report lists them per load condition (a stand-in policy; the real planner's thread scope is tested in
tests/agents/test_agents_search.py)."""

from __future__ import annotations

import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


class _Recorder:
    def __init__(self):
        self.calls = []

    def plan(self, assembly, max_sequences=None, plan_threads=None):
        import torch

        self.calls.append((assembly, plan_threads, torch.get_num_threads()))


def test_each_measurement_plans_new_assemblies_with_its_threads(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import benchmarks.plan_threads as pt
    import experts

    records = [types.SimpleNamespace(assembly=f"a{i}") for i in range(40)]
    monkeypatch.setattr(experts, "load_suite", lambda *a, **k: types.SimpleNamespace(feasible_only=lambda: records))
    policy = _Recorder()
    monkeypatch.setattr(pt, "_policy", lambda args: policy)
    args = pt.Args(plans=3, repeats=2)
    res = pt.run(args)
    measured = policy.calls[3:]  # after the warm-up chunk
    assert len(measured) == 3 * 2 * 2 * 2 and len({a for a, _, _ in policy.calls}) == len(policy.calls)
    assert {(p, t) for _, p, t in measured} == {(1, 1), (None, 2)}  # plan_threads=1, or None at two threads
    assert set(res["ms_per_plan"]) == {"idle", "busy"}
    assert all(len(v) == 2 for by in res["ms_per_plan"].values() for v in by.values())
    md, _ = pt.report(args, res)
    assert "| busy | 2 thread(s) |" in md and "| idle | 1 thread(s) |" in md
    with pytest.raises(SystemExit, match="needs 51 feasible val assemblies"):
        pt.run(pt.Args(plans=3, repeats=4))


def test_the_thread_setting_is_restored(monkeypatch):
    import torch

    monkeypatch.syspath_prepend(str(ROOT))
    import benchmarks.plan_threads as pt

    before = torch.get_num_threads()
    pt._ms_per_plan(_Recorder(), ["a"], 2 if before == 1 else 1)
    assert torch.get_num_threads() == before
