"""The flat level's part of the README's results: planning held-out assemblies, what the defaults give, the
thesis network's ablation, feasibility, imitation versus RL and speed (written by :mod:`benchmarks.summarize`)."""

from __future__ import annotations

from benchmarks._common import md_table
from benchmarks._glance import fmt, load, src_link

__all__ = ["glance_planning", "glance_feasibility", "glance_bc_vs_rl", "glance_speed"]

THESIS_SEQ_AUC = {5: 0.96, 6: 0.93, 7: 0.97}
"""Thesis Fig. 5.3: complete-sequence AUC of its network (4-fold CV, its own simulator and data)."""


def _sequence_rows(rows: list[list[str]]) -> None:
    sp, th = load("sequence_prediction"), load("sequence_prediction_thesis")
    rows.append(["the thesis's network, as the thesis reports it (4-fold CV on its own simulator and data)", "≈52k",
                 *[fmt(THESIS_SEQ_AUC.get(n), 2) for n in range(3, 8)], "-", "\"a few seconds\"", "the thesis, Fig. 5.3"])
    for res, name in ((th, "sequence_prediction_thesis"), (sp, "sequence_prediction")):
        if res is None:
            continue
        for model in res.get("models", []):
            auc = model["seq_auc_by_size"]
            rows.append([model["label"], f"{model['parameters']:,}" if model.get("parameters") else "-",
                         *[fmt(auc.get(str(n))) for n in range(3, 8)], fmt(model["replay_success"], 4, pct=True),
                         fmt(model.get("plan_ms_median_7"), 1) + " ms", src_link(name)])


def _split_text(res: dict | None) -> str:
    if not res or not res.get("per_fold"):
        return ""
    f = res["per_fold"][0]
    return (f"`{res['dataset']}`, fold {f['fold']} of a {res['folds']}-fold split: {f['num_train']:,} training and "
            f"{f['num_test']:,} held-out feasible assemblies of 3-7 parts")


def glance_planning(out: list[str]) -> None:
    """Sequence prediction, the defaults and the thesis network's ablation."""
    rows: list[list[str]] = []
    _sequence_rows(rows)
    if rows:
        split = _split_text(load("sequence_prediction"))
        out += ["**Planning held-out feasible assemblies** (complete-sequence PR AUC per assembly size, thesis "
                f"Sec. 5.3.1; {split}; top-1 replay = the top-ranked plan replayed through `AssemblySeq-v0`; "
                "every row but the pruned ones plans model-only):", "",
                md_table(["model (variant, head)", "parameters", "A3", "A4", "A5", "A6", "A7", "top-1 replay",
                          "plan time, 7 parts", "source"], rows)]
        out += ["", "The learned validity model is exact here, and that is why it is easy: validity in this "
                "simulator is pairwise and state-independent by construction (a fixed descent per grasp variant), "
                "and the model is given the grasp set; it learns per-grasp reachability and per-pair collisions "
                "from the part poses and composes them exactly for every state, so up to those facts' error it "
                "retrieves exactly the expert sequences. The thesis network has to learn the expert's action sets "
                "directly, and does not fit this environment (see the ablation below).", ""]
    dp = load("default_planner")
    if dp:
        out += ["**What a new user gets**: `agents.train_bc(records, epochs=15, seed=0)` and nothing else, on "
                f"{dp['runs'][0]['train_assemblies']:,} freshly generated feasible assemblies, evaluated on the "
                "held-out feasible ones of the same robot:", ""]
        labels = (("default", "defaults: relational network + learned validity model (head validity)"),
                  ("thesis", "`network=\"thesis\", validity=False`"))
        out += [md_table(["robot", "model", "top-1 replay", "episodes with an invalid action (`agents.evaluate`)",
                          "source"],
                         [[r["robot"], label, fmt(r[key]["replay_success"], 3, pct=True),
                           fmt(r[key]["episodes"]["invalid_rate"], 3, pct=True), src_link("default_planner")]
                          for r in dp["runs"] for key, label in labels if key in r]), ""]
    ab = load("ablations")
    if ab and ab.get("variants"):
        res = ab["variants"]["results"]
        single = {k: v for k, v in res.items() if v["label"].startswith("thesis + ") and v["label"].count(" + ") == 1}
        if "thesis" in res and single and "relational" in res:
            k = max(single, key=lambda k: single[k]["replay_success"])
            out += [f"**The thesis network, understood** ({src_link('ablations')}; table in benchmarks/README): the one "
                    f"change that helps it most is *{single[k]['label']}* (top-1 replay "
                    f"{fmt(res['thesis']['replay_success'], 3, pct=True)} -> {fmt(single[k]['replay_success'], 3, pct=True)}): "
                    "a part cannot see which other parts are placed when the assembled-flag enters only its own "
                    "part node. No single change of that kind comes close to relational attention over the part "
                    f"graph with the flags as inputs ({fmt(res['relational']['replay_success'], 3, pct=True)}).", ""]


def glance_feasibility(out: list[str]) -> None:
    """Feasibility from feasible assemblies only, and the FeasibilityFilter."""
    fe = load("feasibility")
    if not fe:
        return
    per = fe["by_train_size"]
    sizes = [n for n in ("5", "6") if n in per]
    if not sizes:
        return
    thesis = fe.get("thesis_table_5_2", {})
    out += ["**Predicting feasibility from feasible assemblies only** (ROC AUC on balanced test sets, fitted and "
            "tested on the same size, thesis Table 5.2; `binary` rows also train on infeasible ones):", ""]
    rows = []
    for s in fe["scorers"]:
        aucs = [fmt(per[n][s]["by_test_size"][n]["roc_auc"]) if per[n].get(s) else "not run" for n in sizes]
        th = thesis.get(s)
        tcol = " / ".join(f"{v:.2f}" for v in th[: len(sizes)]) if th else "-"
        rows.append([f"`{s}`", *aucs, tcol, src_link("feasibility")])
    out.append(md_table(["scorer", *[f"A{n}" for n in sizes], "thesis " + " / ".join(f"A{n}" for n in sizes),
                         "source"], rows))
    def aucs_of(net: str) -> list[float]:  # the latent scorers' ROC AUCs of one network, from the figures above
        return [per[n][sc]["by_test_size"][n]["roc_auc"] for sc in fe["scorers"] if f"[latent, {net}]" in sc
                for n in sizes if per[n].get(sc)]

    def auc_range(net: str) -> str:
        v = aucs_of(net)
        return f"ROC AUC {min(v):.2f}-{max(v):.2f}" if v else "not run"

    thesis_top, rel_top = max(aucs_of("thesis") or [0.0]), max(aucs_of("relational") or [0.0])
    thesis_says = "separates nothing" if thesis_top < 0.6 else "separates some" if thesis_top < 0.8 else "separates"
    rel_says = "carries only part of the signal" if rel_top < 0.9 else "carries most of the signal"
    out += ["", "Why the validity rows are easy: the learned validity model predicts the simulator's own facts "
            "(per-grasp reachability, per-pair collisions; state-independent by construction) from feasible "
            "assemblies, and the score is the best order those predictions allow, so infeasibility follows from "
            f"them. The thesis network's pooled latent {thesis_says} here ({auc_range('thesis')}; chance is "
            "0.5): like its sequence prediction above, it does not fit this environment, and the relational "
            f"network's latent {rel_says} ({auc_range('relational')})."]
    if any("not run" in line for line in out):
        out[-1] += " `not run`: left out of this result for time."
    bk = fe.get("by_kind") or {}
    b, th = "set_size[binary, relational]", thesis.get("set_size[binary, thesis]")
    if th and b in fe["scorers"] and all(b in (bk.get(n) or {}).get("roc_auc", {}) for n in sizes):
        got = [per[n][b]["by_test_size"][n]["roc_auc"] for n in sizes]
        verdict = "is reproduced" if all(g >= t - 0.02 for g, t in zip(got, th, strict=False)) else "is not reproduced"
        kind_auc = {k: " / ".join(fmt(bk[n]["roc_auc"][b].get(k)) for n in sizes)
                    for k in ("ordering_conflict", "unreachable_part")}
        share = " / ".join(f"{bk[n]['infeasible_by_kind'].get('unreachable_part', 0)} of "
                           f"{sum(bk[n]['infeasible_by_kind'].values())}" for n in sizes)
        un_ok = all((bk[n]["roc_auc"][b].get("unreachable_part") or 0) >= 0.8 for n in sizes)
        out[-1] += (f" The thesis's binary baseline ({' / '.join(f'{v:.2f}' for v in th[:len(sizes)])}) {verdict} "
                    f"here: trained on infeasible assemblies too, the relational network reaches "
                    f"{' / '.join(fmt(g) for g in got)}. It separates the infeasible assemblies with an ordering "
                    f"conflict ({kind_auc['ordering_conflict']}) {'and' if un_ok else 'but not'} those with an unreachable part "
                    f"({kind_auc['unreachable_part']}; {share} infeasible test assemblies), by-kind table in "
                    "[benchmarks/README.md](benchmarks/README.md).")
    w = (fe.get("wrapper") or {}).get("by_scorer", {})
    if w:
        out += ["", "`asp_gym.wrappers.FeasibilityFilter` on natural 3-7-part episodes, thresholds from feasible "
                "data only: " + "; ".join(
                    f"`{s}` rejects {fmt(r['infeasible_rejected'], 3, pct=True)} of infeasible and "
                    f"{fmt(r['feasible_rejected'], 3, pct=True)} of feasible episodes, "
                    f"{r['cpu_ms_mean']:.1f} ms of CPU per assembly" for s, r in w.items()) + f" ({src_link('feasibility')})."]
    out.append("")


def glance_bc_vs_rl(out: list[str]) -> None:
    """Imitation versus RL on one dataset split (single seed, with learning curves): one line; the table is in
    benchmarks/README.md, the citable comparison is the leaderboard."""
    res = load("bc_vs_rl")
    if not res or not res.get("jobs"):
        return
    jobs = res["jobs"]
    long_run = ((load("bc_vs_rl_long") or {}).get("jobs") or {}).get("maskable_ppo_graph")
    bc = max((v for k, v in jobs.items() if k.startswith("bc_")), key=lambda v: v["demos"], default=None)
    parts = []
    if bc:
        parts.append(f"BC with {bc['demos']:,} demonstrations {fmt(bc['greedy']['success_rate'], 3, pct=True)}")
    if "maskable_ppo_graph" in jobs:
        v = jobs["maskable_ppo_graph"]
        parts.append(f"MaskablePPO + graph {fmt(v['greedy']['success_rate'], 3, pct=True)} after "
                     f"{v['timesteps']:,} env steps")
    if long_run:
        parts.append(f"{fmt(long_run['greedy']['success_rate'], 3, pct=True)} after {long_run['timesteps']:,} "
                     f"({long_run['train_seconds']:.0f} s; {src_link('bc_vs_rl_long')})")
    fast = ((load("bc_vs_rl_long_s13") or {}).get("jobs") or {}).get("maskable_ppo_graph")
    three = ((load("bc_vs_rl_long_h1_final") or {}).get("jobs") or {}).get("maskable_ppo_graph")
    if fast:  # the same 500k check with RLConfig's current defaults (issue 23)
        parts.append(f"and with today's `RLConfig` defaults (32 envs x 32 steps, 2 epochs of 512) "
                     f"{fmt(fast['greedy']['success_rate'], 3, pct=True)} after {fast['timesteps']:,} "
                     f"({fast['train_seconds']:.0f} s, {fast['steps_per_s']:.0f} env steps/s; "
                     f"{src_link('bc_vs_rl_long_s13')}" + (
                         f"; with 3 epochs {fmt(three['greedy']['success_rate'], 3, pct=True)}, "
                         f"{src_link('bc_vs_rl_long_h1_final')}" if three else "") + ")")
    out += [f"The earlier one-seed comparison on {res['test_assemblies']} held-out feasible assemblies of a dataset "
            f"split, with learning curves and MLP extractors, is in benchmarks/README.md: greedy success "
            f"{', '.join(parts)} ({src_link('bc_vs_rl')}).", ""]


def glance_speed(out: list[str]) -> None:
    """Planning, env and expert speed."""
    speed = []
    pt = load("planning_time")
    if pt:
        sizes = [n for n in ("7", "15") if n in pt["by_size"] and "validity" in pt["by_size"][n]]
        if sizes:
            d = [pt["by_size"][n]["validity"] for n in sizes]
            speed.append("planning with the learned validity model: median " + " and ".join(
                f"{fmt(x['plan_ms_median'], 1)} ms ({n} parts)" for n, x in zip(sizes, d, strict=True)) + ", top-1 replay " +
                " / ".join(fmt(x["replay_success"], 3, pct=True) for x in d) +
                f" ({src_link('planning_time')}; the thesis: \"a few seconds\")")
    ts = load("training_speed")
    if ts:
        speed.append(_training_speed(ts))
    et = load("env_throughput")
    if et:
        speed.append(f"`AssemblySeq-v0` with cached validity tables: {et['steps_per_s_wrapped']:,.0f} steps/s "
                     f"(`gym.make`-wrapped, one core; {src_link('env_throughput')})")
    xt = load("expert_throughput")
    if xt:
        speed.append(f"expert labelling (MuJoCo table + exact search), 3-7 part mix: "
                     f"{xt['mix_3_7']['rate_per_s']:,.0f} assemblies/s per core ({src_link('expert_throughput')})")
    et = load("episode_throughput")
    if et:
        speed.append(f"episodes from a 20k-record dataset (stored tables, no MuJoCo at reset): "
                     f"{et['pool']['warm']['steps_per_cpu_s']:,.0f} masked-random steps and "
                     f"{et['resets_parsed_records']['per_cpu_s']:,.0f} resets per CPU-second "
                     f"({src_link('episode_throughput')})")
    if speed:
        out += ["**Speed**:", ""] + [f"* {s}" for s in speed] + [""]


def _training_speed(ts: dict) -> str:
    """The RL and BC training speed line of :func:`glance_speed` (medians over the repeats)."""
    import statistics

    def med(what: str, code: str, key: str) -> float | None:
        vals = [r[key] for r in ts["rows"] if r["what"] == what and r["code"] == code and key in r]
        return statistics.median(vals) if vals else None

    what = "maskable_ppo + graph"
    steady, whole = med(what, "after", "steady_steps_per_s"), med(what, "after", "steps_per_s")
    line = ("RL training, MaskablePPO + graph extractor with the defaults (one thread): "
            + (f"{steady:,.0f} env steps/s steady, " if steady else "") + f"{whole:,.0f} over a whole run")
    if ts.get("before"):
        b_steady, b_whole = med(what, "before", "steady_steps_per_s"), med(what, "before", "steps_per_s")
        line += (f" (`{ts['before']}`, where issue 23 started: " + (f"{b_steady:,.0f} / " if b_steady else "")
                 + f"{b_whole:,.0f})")
    bc, bc_before = med("train_bc defaults", "after", "wall_s"), med("train_bc defaults", "before", "wall_s")
    if bc:
        line += f"; `train_bc` defaults on 1,200 assemblies {bc:.0f} s" + (f" ({bc_before:.0f} s)" if bc_before else "")
    return line + f" ({src_link('training_speed')}; the machine's speed drifts: see its calibration row)"
