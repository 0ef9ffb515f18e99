"""The rows and the Markdown of :mod:`benchmarks.leaderboard`, from its stored jobs.

A leaderboard row is one agent (``rows`` of the result file): ``oracle`` is true for the rows whose every
figure reads the env's validity table or mask (the expert, masked-random and the masked-random + oracle
search control); ``results[split][mode]`` holds each mode's figures, the mode marked ``oracle`` when it reads
the env's validity table (oracle search, the expert) and ``privileged`` when it reads the table or the env's
action mask; intervals are ``ci95``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from benchmarks import _common as C
from benchmarks._leaderboard_agents import AGENTS, AgentSpec

__all__ = ["leaderboard_rows", "markdown", "row_from_dict"]

_MODES = ("greedy", "model-only search", "oracle search")


def row_from_dict(d: Mapping[str, Any]):
    """An :class:`agents.benchmark_result.Row` from its ``to_dict()``."""
    from agents.benchmark_result import Row

    d = dict(d)
    for k in ("success_ci95", "dead_end_ci95", "invalid_ci95"):
        if d.get(k) is not None:
            d[k] = tuple(d[k])
    d["per_seed"] = tuple(d.get("per_seed") or ())
    return Row(**d)


def _entry(row, spec: AgentSpec | None) -> dict[str, Any]:
    """One mode's figures as the leaderboard stores them."""
    reads_table = row.oracle or (spec is not None and spec.kind == "expert")
    mask = spec is not None and spec.env_mask and row.mode == "greedy"
    out = {"oracle": bool(reads_table), "privileged": bool(reads_table or mask), "given": row.given,
           "episodes": row.episodes, "skipped": row.skipped}
    if row.skipped is None:
        out.update(success=row.success_rate, ci95=row.success_ci95, dead_end=row.dead_end_rate,
                   dead_end_ci95=row.dead_end_ci95, invalid=row.invalid_rate, invalid_ci95=row.invalid_ci95,
                   interval=row.interval, states_per_success=row.nodes_per_success,
                   plan_ms_median=row.plan_ms_median, plan_ms_p90=row.plan_ms_p90,
                   per_seed=[dict(p) for p in row.per_seed])
    return out


def _results(rows: Sequence, spec: AgentSpec | None) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        out.setdefault(r.split, {})[r.mode] = _entry(r, spec)
    return out


def _merged(per_seed: Sequence[Sequence], seeds: Sequence[int]) -> list:
    from agents.benchmark_scoring import over_seeds

    return list(per_seed[0]) if len(per_seed) == 1 else over_seeds(per_seed, seeds)


def _given(spec: AgentSpec, args, training: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    given: dict[str, Any] = {"inputs": spec.inputs, "env_mask": spec.env_mask}
    if spec.kind == "bc":
        t = training[0] if training else {}
        given.update(demonstrations=t.get("demonstrations"), train_records=t.get("train_records"),
                     network=spec.option, validity_model=spec.validity,
                     selection=f"early stopping on the val loss of the first {args.bc_val} val records "
                               f"(<= {args.bc_epochs} epochs, patience {args.bc_patience})")
    elif spec.kind == "rl":
        t = training[0] if training else {}
        given.update(algorithm=spec.option, extractor="graph", env_steps=args.rl_steps,
                     train_assemblies=t.get("train_assemblies"), demonstrations=0,
                     selection=f"the checkpoint with the best greedy success on the first {args.rl_val} val "
                               f"records, evaluated every {args.rl_eval_every} env steps")
    return given


def _base(spec_name: str, oracle: bool, given: Mapping[str, Any], command: str, code: Any) -> dict[str, Any]:
    return {"agent": spec_name, "oracle": oracle, "given": dict(given), "command": command, "code_version": code}


def leaderboard_rows(args, res: Mapping[str, Any], command: str) -> list[dict[str, Any]]:
    """One row per agent with a stored result (and the control), in the leaderboard's order."""
    jobs, code, out = res["jobs"], res["code_version"], []
    for spec in AGENTS:
        if spec.kind in ("expert", "masked-random"):
            job = jobs.get(spec.name)
            if job is None:
                continue
            rows = [row_from_dict(r) for r in job["benchmark"]["rows"]]
            own = [r for r in rows if r.agent == spec.name and r.mode == "greedy"]
            out.append({**_base(spec.name, True, _given(spec, args, ()), command, code), "seeds": [],
                        "results": _results(own, spec)})
            control = [r for r in rows if r.agent == "masked-random" and r.mode == "oracle search"]
            if control:
                out.append({**_base("masked-random + oracle search (control)", True,
                                    {"inputs": "PRIVILEGED: a uniformly random search order pruned by the "
                                               "env's validity table", "env_mask": True}, command, code),
                            "seeds": [], "results": _results(control, None)})
            continue
        seeds = [s for s in args.seeds if f"{spec.name}-s{s}" in jobs]
        if not seeds:
            continue
        per_seed = [[row_from_dict(r) for r in jobs[f"{spec.name}-s{s}"]["benchmark"]["rows"]] for s in seeds]
        training = [jobs[f"{spec.name}-s{s}"]["training"] for s in seeds]
        out.append({**_base(spec.name, False, _given(spec, args, training), command, code), "seeds": seeds,
                    "seeds_missing": [s for s in args.seeds if s not in seeds], "training": training,
                    "results": _results(_merged(per_seed, seeds), spec)})
    return out


def _cell(e: Mapping[str, Any] | None, key: str = "success") -> str:
    if e is None:
        return "-"
    if e.get("skipped"):
        return "n/a"
    v, ci = e.get(key), e.get("ci95" if key == "success" else f"{key}_ci95")
    if v is None:
        return "-"
    return f"{v:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{v:.3f}"


def _num(v, nd: int = 1) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _main_table(rows: Sequence[Mapping[str, Any]], split: str) -> str:
    lines = []
    for r in rows:
        res = r["results"].get(split, {})
        g, m, o = (res.get(k) for k in _MODES)
        name = f"{r['agent']} (privileged)" if r["oracle"] else r["agent"]
        per_seed = ", ".join(f"{p['success_rate']:.3f}" for p in (g or {}).get("per_seed") or ()) or "-"
        lines.append([name, _cell(g), _cell(g, "dead_end"), _cell(g, "invalid"), _cell(m), _cell(o), per_seed])
    return C.md_table(["agent", "greedy success [95% CI]", "greedy dead end", "greedy invalid",
                       "model-only search", "oracle search (privileged)", "greedy per training seed"], lines)


def _detail_table(rows: Sequence[Mapping[str, Any]], split: str) -> str:
    lines = []
    for r in rows:
        for mode, e in r["results"].get(split, {}).items():
            if e.get("skipped"):
                lines.append([r["agent"], mode, "n/a: " + e["skipped"], "", "", "", "", "", ""])
                continue
            flag = "oracle" if e["oracle"] else ("env mask" if e["privileged"] else "no")
            lines.append([r["agent"], mode, flag, _cell(e), _cell(e, "dead_end"), _cell(e, "invalid"),
                          _num(e.get("states_per_success")), f"{_num(e.get('plan_ms_median'))} / "
                          f"{_num(e.get('plan_ms_p90'))}", e.get("interval") or ""])
    return C.md_table(["agent", "mode", "privileged", "success [95% CI]", "dead end", "invalid",
                       "states / success", "plan ms median / p90", "interval"], lines)


def _given_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    out = []
    for r in rows:
        g = r["given"]
        extra = []
        if g.get("demonstrations") is not None:
            extra.append(f"{g['demonstrations']} demonstrations")
        if g.get("env_steps"):
            extra.append(f"{g['env_steps']:,} env steps per seed on {g.get('train_assemblies')} train assemblies")
        if g.get("selection"):
            extra.append(f"selection: {g['selection']}")
        out.append(f"- **{r['agent']}**: {g['inputs']}" + (f"; {'; '.join(extra)}" if extra else "") + ".")
    return out


def _runs(res: Mapping[str, Any]) -> str:
    """The commands that computed the stored jobs, their summed wall time and the load around them."""
    jobs = [j for j in res["jobs"].values() if "command" in j]
    if not jobs:
        return ""
    loads = [x for j in jobs for x in (j["load_average"]["start"][0], j["load_average"]["end"][0])]
    commands = sorted({j["command"] for j in jobs})
    return (f" The {len(jobs)} jobs took {sum(j['seconds'] for j in jobs):,.0f} s of wall time in all, at 1-minute "
            f"load averages {min(loads):.1f}-{max(loads):.1f}; computed by " + ", ".join(f"`{c}`" for c in commands)
            + ".")


def markdown(args, res: Mapping[str, Any]) -> str:
    rows = res["rows"]
    parts = [
        "## Leaderboard",
        "",
        f"Source: {res['source']} (`agents.benchmark`); the first {args.max_assemblies} records of each scored "
        f"split; search time budget {args.time_budget_ms:g} ms per episode (both search modes and the control); "
        f"trained rows: mean over training seeds {list(args.seeds)} with a t interval (each seed's Wilson "
        "interval in the JSON); other rows: Wilson interval over assemblies. *Privileged* rows read the env's "
        "validity table or action mask: they are not learned figures. Budget: BC on the first "
        f"{args.bc_train} train records, at most {args.bc_epochs} epochs; RL {args.rl_steps:,} env steps per "
        f"seed. Code version {res['code_version']}.{_runs(res)}",
        "",
        f"Scored splits: {', '.join(args.splits)}. Plan times were measured on a shared 2-core machine (the "
        "load average of each job is in the JSON): upper bounds. A search stops at its time budget, so the "
        "search columns depend on the machine's speed where the budget binds.",
    ]
    for split in args.splits:
        parts += ["", f"### {split}", "", _main_table(rows, split), "", f"#### {split}: every mode", "",
                  _detail_table(rows, split)]
    parts += ["", "### What each row is given", "", *_given_lines(rows)]
    return "\n".join(parts) + "\n"
