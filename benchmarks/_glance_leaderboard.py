"""The leaderboard, the README's part (written by :mod:`benchmarks.summarize` from
``benchmarks/results/leaderboard.json``; the full table with every mode is in benchmarks/README.md)."""

from __future__ import annotations

from benchmarks._common import md_table
from benchmarks._glance import fmt, load, src_link

__all__ = ["glance_leaderboard"]


def _given(row: dict) -> str:
    """What the agent is given, in a few words, from the row's ``given``."""
    g = row.get("given") or {}
    if row.get("oracle"):
        return "PRIVILEGED: " + ("the env's validity table" if "table" in g.get("inputs", "") else "the env's mask")
    parts = []
    if g.get("demonstrations"):
        parts.append(f"{g['demonstrations']:,} demonstrations")
    if g.get("env_steps"):
        parts.append(f"{g['env_steps']:,} env steps")
    if g.get("validity_model"):
        parts.append("their validity tables (grasp set, support rule)")
    if g.get("env_mask"):
        parts.append("PRIVILEGED: the env's mask")
    return ", ".join(parts) or "-"


def _cell(results: dict, mode: str, key: str = "success") -> str:
    r = results.get(mode)
    if not r or r.get(key) is None:
        return "-"
    ci = r.get("ci95" if key == "success" else f"{key}_ci95")
    return f"{fmt(r[key], 3, pct=True)}" + (f" [{fmt(ci[0], 3, pct=True)}, {fmt(ci[1], 3, pct=True)}]"
                                            if ci and key == "success" else "")


def glance_leaderboard(out: list[str]) -> None:
    """The leaderboard's test rows: greedy, model-only and oracle search, what each agent is given."""
    lb = load("leaderboard")
    if not lb or not lb.get("rows"):
        return
    a = lb["args"]
    split = a["splits"][0]
    rows = []
    for r in lb["rows"]:
        res = r["results"].get(split, {})
        seeds = f"{len(r['seeds'])} seeds" if r.get("seeds") else "-"
        name = f"{r['agent']} (`train_bc` default models, thesis budget)" if r["agent"] == "bc-relational-validity" else r["agent"]
        rows.append([name, _given(r), seeds, _cell(res, "greedy"), _cell(res, "greedy", "invalid"),
                     _cell(res, "model-only search"), _cell(res, "oracle search")])
    oracle = [r["results"][split]["oracle search"]["success"] for r in lb["rows"]
              if "oracle search" in r["results"].get(split, {}) and r["results"][split]["oracle search"].get("success")
              is not None]
    span = f"{fmt(min(oracle), 3, pct=True)}-{fmt(max(oracle), 3, pct=True)}" if oracle else "-"
    out += [f"**Leaderboard** ({a['suite']} `{split}`, its first {a['max_assemblies']} assemblies, about 10% of them "
            f"infeasible, so {fmt(0.9, 3, pct=True)} is the ceiling; `agents.benchmark`; BC on {a['bc_train']:,} `train` "
            f"records, RL {a['rl_steps']:,} env steps, both selected on `val`; trained rows: mean over training seeds "
            f"with a t interval; search: {a['time_budget_ms']:g} ms per episode; model-only search uses the "
            f"agent's own probabilities and validity, oracle search the env's table, which brings every agent and "
            f"the masked-random control to {span}: it measures the simulator, not the model; "
            f"{src_link('leaderboard')}):", "",
            md_table(["agent", "given", "seeds", "greedy success", "greedy invalid", "model-only search",
                      "oracle search (privileged)"], rows), ""]
