"""Learning on the 3D level, the README's part: which planner wins on ``frames3d`` and what it is given, the
pairwise validity model's drop from the flat level, BC against RL, and feasibility by kind (written by
:mod:`benchmarks.summarize`)."""

from __future__ import annotations

from benchmarks._common import md_table
from benchmarks._glance import fmt, load, src_link

__all__ = ["glance_frames3d_learning"]

_PLANNERS = (  # (result key, label, what it is given besides the 3D graph / poses)
    ("thesis", "thesis network", "demonstrations; stable / held flags from the rule"),
    ("relational", "relational network", "demonstrations; stable / held flags from the rule"),
    ("pairwise", "pairwise learned validity model", "the grasp set, contact; no stability"),
    ("setdep_learned", "validity model + learned stability rule", "the grasp set, contact, bolted clusters, "
                                                                   "holder rule, hold budget"),
    ("setdep", "set-dependent validity model (**default**)", "the grasp set, contact, GIVEN the stability rule "
                                                            "and the hold budget"),
)


def _rate(r: dict | None) -> str:
    if not r:
        return "-"
    lo, hi = r["ci95"]
    return f"{fmt(r['rate'], 3, pct=True)} [{fmt(lo, 3, pct=True)}, {fmt(hi, 3, pct=True)}]"


def _whole(key: str, full: dict | None, full_learned: dict | None) -> dict | None:
    """The planner's 8-12-part result when fitted on the whole train split (``transfer_frames3d*``), if run."""
    res = full_learned if key == "setdep_learned" else full if key in ("pairwise", "setdep") else None
    return (res or {}).get("aggregate", {}).get(key)


def _planning_rows(cv: dict, learned: dict | None, full: dict | None, full_learned: dict | None) -> list[list[str]]:
    rows = []
    for key, label, given in _PLANNERS:
        res, name = (learned, "sequence_prediction_frames3d_learned") if key == "setdep_learned" else \
            (cv, "sequence_prediction_frames3d")
        if not res or key not in res["aggregate"]["cv"]:
            continue
        a, t = res["aggregate"]["cv"][key], res["aggregate"]["transfer"].get(key)
        whole = _whole(key, full, full_learned)
        rows.append([label, given, _rate(a["replay"]), fmt(a["seq_auc_macro"]), _rate(t["replay"] if t else None),
                     _rate(whole["replay"]) if whole else "-", src_link(name)])
    return rows


def _pct(x: float) -> str:
    return fmt(x, 3, pct=True)


def _learned_sentence(learned: dict | None, full_learned: dict | None, target: float = 0.9) -> str:
    """What learning the stability rule too costs, from the figures (empty when it was not run)."""
    if not learned or "setdep_learned" not in learned["aggregate"]["cv"]:
        return ""
    cv = learned["aggregate"]["cv"]["setdep_learned"]["replay"]["rate"]
    t = learned["aggregate"]["transfer"].get("setdep_learned")
    whole = _whole("setdep_learned", None, full_learned)
    parts = [f"{_pct(t['replay']['rate'])} at 8-12 parts from {learned['folds'][0]['train']} training frames"] if t \
        else []
    if whole:
        parts.append(f"{_pct(whole['replay']['rate'])} fitted on the whole train split")
    met = [how for x, how in ((t, "per fold"), (whole, "fitted on the whole train split")) if x
           and x["replay"]["rate"] >= target]
    verdict = f"it meets the {_pct(target)} target at 8-12 parts {met[-1]}" if met else \
        f"below the {_pct(target)} target at 8-12 parts"
    return (f" With the stability rule learned too (nothing about stability given but the bolted clusters, the holder "
            f"rule and the budget): {_pct(cv)} at 3-7 parts, {', '.join(parts)}; {verdict}.")


def _winner_sentence(cv: dict) -> str:
    """Where the set-dependent model beats the pairwise one: at 3-7 parts only when their intervals part."""
    agg = cv["aggregate"]
    sd, pw = agg["cv"].get("setdep"), agg["cv"].get("pairwise")
    if not sd or not pw:
        return "The set-dependent model is the default"
    lo_sd, hi_sd = sd["replay"]["ci95"]
    lo_pw, hi_pw = pw["replay"]["ci95"]
    small = "wins at 3-7 parts" if lo_sd > hi_pw else (
        f"is within noise of the pairwise one at 3-7 parts ({_pct(sd['replay']['rate'])} against "
        f"{_pct(pw['replay']['rate'])}, overlapping intervals)" if lo_pw <= hi_sd else "loses at 3-7 parts")
    t_sd, t_pw = (agg["transfer"].get(k, {}).get("replay", {}).get("rate") for k in ("setdep", "pairwise"))
    large = f" and wins at 8-12 ({_pct(t_sd)} against {_pct(t_pw)})" if t_sd is not None and t_pw is not None \
        and t_sd > t_pw else ""
    return f"The set-dependent model {small}{large}"


def _networks_sentence(cv: dict, target: float = 0.9) -> str:
    rates = {k: cv["aggregate"]["transfer"][k]["replay"]["rate"] for k in ("thesis", "relational")
             if k in cv["aggregate"]["transfer"]}
    if not rates:
        return ""
    best = max(rates, key=rates.get)
    side = "below" if rates[best] < target else "at or above"
    return (f" The networks alone reach at most {_pct(rates[best])} at 8-12 parts (the {best} network), {side} the "
            f"{_pct(target)} target.")


def _rl_line(res: dict) -> str:
    from agents.intervals import t_interval

    jobs = res["jobs"]

    def mean(keys, field):
        vals = [jobs[k][field]["success_rate"] for k in keys]
        t = t_interval(vals) if len(vals) > 1 else None
        ci = f" [{fmt(max(t[1], 0.0), 3, pct=True)}, {fmt(min(t[2], 1.0), 3, pct=True)}]" if t else ""
        return f"{fmt(sum(vals) / len(vals), 3, pct=True)}{ci}"

    rl = sorted(k for k in jobs if k.startswith("rl_"))
    if not rl:
        return ""
    bc = sorted(k for k in jobs if k.startswith("bc_"))
    default = sorted(k for k in jobs if k.startswith("bcdef_"))
    steps = sum(jobs[k]["timesteps"] for k in rl) / len(rl)
    dflt = (f"; `train_bc` defaults (the relational network and the 3D validity model, GIVEN the stability rule), "
            f"planning each episode model-only without the mask, {mean(default, 'test')}") if default else ""
    alone = (f"; BC with the relational network alone {mean(bc, 'test_masked')} greedy within the mask, "
             f"{mean(bc, 'test_unmasked')} without it") if bc else ""
    return (f"BC against RL on {res['test_assemblies']} held-out feasible frames (trained on "
            f"{res['train_assemblies']} feasible `train` records, selected on `val`, {len(rl)} seeds, mean and t "
            f"interval): MaskablePPO + graph extractor {mean(rl, 'test')} greedy success after {steps:,.0f} env "
            f"steps (given the env's mask: privileged){alone}{dflt} ({src_link('bc_vs_rl_frames3d')}).")


def _why(scorer: str) -> str:
    """What the chosen scorer is given, and why a near-perfect figure is easy for it."""
    if scorer == "validity":
        return ("; it is the set-dependent validity model's best complete order, given the stability rule and the "
                "hold budget, so infeasibility follows from facts it learns almost exactly (as on the flat level)")
    return "; it is given the stability rule on the finished frame" if "final stability" in scorer else ""


def _feasibility_line(fe: dict) -> str | None:
    best = fe.get("best")
    scorers = fe.get("by_scorer") or {}
    if best not in scorers or "test-infeasible" not in scorers[best]["splits"]:
        return None
    r = scorers[best]["splits"]["test-infeasible"]
    kinds = ", ".join(f"{k.replace('_', ' ')} {fmt(v['roc_auc'])}" for k, v in sorted(r["by_kind"].items())
                      if v.get("n", 0) >= 10)
    flow = (scorers.get("flow[latent, relational]") or {}).get("splits", {}).get("test-infeasible")
    thesis = " / ".join(f"{v:.2f}" for v in (fe.get("thesis_flow_auc_flat") or {}).values())
    flow_txt = (f"; the flow on the relational network's latent alone {fmt(flow['roc_auc'])} (the thesis's flow, on "
                f"its flat level: {thesis})") if flow else ""
    w = fe.get("filter") or {}
    filt = (f" `FeasibilityFilter` with it on the {w['episodes']:,} natural `test` episodes rejects "
            f"{fmt(w['infeasible_rejected']['share'], 3, pct=True)} of infeasible and "
            f"{fmt(w['feasible_rejected']['share'], 3, pct=True)} of feasible ones (targets 95% / 2%).") if w else ""
    return (f"Feasibility from feasible frames only ({fe['train_records']:,} feasible `train` records; "
            f"`test-infeasible`, 250 + 250): `{best}`, chosen on `val`, ROC AUC {fmt(r['roc_auc'])} ({kinds}; "
            f"kinds with at least 10 frames){_why(best)}{flow_txt} "
            f"({src_link('feasibility_frames3d')}).{_rare_kinds(best)}{filt}")


def _rare_kinds(best: str) -> str:
    """The rare kinds, drawn apart (``feasibility_frames3d_kinds``), when scored with the same scorer."""
    rk = load("feasibility_frames3d_kinds")
    if not rk or rk.get("scorer") != best or not rk.get("by_kind"):
        return ""
    parts = []
    for kind, r in rk["by_kind"].items():
        lo, hi = r["roc_auc_ci95"] or (float("nan"), float("nan"))
        parts.append(f"{kind.replace('_', ' ')} ({r['n']} frames; {r['in_test_infeasible']} in the split"
                     f"{_RARE_NOTES.get(kind, '')}) {fmt(r['roc_auc'])} [{fmt(lo)}, {fmt(hi)}], "
                     f"{fmt(r['rejected']['share'], 3, pct=True)} rejected at the val threshold")
    return (" The rare kinds, drawn apart: " + "; ".join(parts) + f" ({src_link('feasibility_frames3d_kinds')}).")


_RARE_NOTES = {"over_hold_budget": "; given the hold budget",
               "unreachable_part": "; parts placed beyond the natural reach, out of the training distribution"}
"""What makes a rare kind's figure easy or hard, next to it."""


def glance_frames3d_learning(out: list[str]) -> None:
    """Planners, the pairwise drop, BC against RL and feasibility on the 3D level."""
    cv, learned, full, full_learned = (load(n) for n in (
        "sequence_prediction_frames3d", "sequence_prediction_frames3d_learned", "transfer_frames3d",
        "transfer_frames3d_learned"))
    if not cv:
        return
    f0 = cv["folds"][0]
    whole_n = f"all {full['train_records']:,}" if full else "all"
    out += [f"**Learning on the 3D level** (frames3d-v0; top-1 replay = the top plan stepped through "
            f"`AssemblySeq3D-v0`; 3-7 parts: {len(cv['folds'])} folds of a {cv['args']['folds']}-fold split of "
            f"{cv['num_used']} feasible `train` records, {f0['train']} training and {f0['test']} held-out each; "
            f"8-12 parts: the {cv['transfer_records']} feasible `test-large` frames, one model per fold of the first "
            f"{cv['args']['transfer_seeds']} (and, last column, fitted on {whole_n} `train` records, 3 seeds); "
            "Wilson intervals over plans (assemblies x models); no simulator at plan time):", "",
            md_table(["planner", "given", "top-1 replay, 3-7 parts", "seq AUC", "8-12 parts", "8-12, whole train",
                      "source"], _planning_rows(cv, learned, full, full_learned)), ""]
    ref = cv.get("flat_reference", {}).get("pairwise")
    pw = cv["aggregate"]["cv"].get("pairwise")
    if ref and pw:
        pt = cv["aggregate"]["transfer"]["pairwise"]["replay"]["rate"]
        sd = _whole("setdep", full, None)
        easy = (f", which is also why its {_pct(sd['replay']['rate'])} at 8-12 parts from the whole train split is "
                "easy: as on the flat level, only per-grasp reach and per-pair blocking are left to learn") if sd \
            else ""
        out += [f"The pairwise learned validity model, flat against 3D: top-1 replay {_pct(ref['replay'])} -> "
                f"{_pct(pw['replay']['rate'])}, sequence AUC {fmt(ref['seq_auc_macro'])} -> "
                f"{fmt(pw['seq_auc_macro'])} at 3-7 parts, {_pct(pt)} at 8-12: small frames rarely need more than "
                f"pairwise facts, larger ones do. {_winner_sentence(cv)} because it is given the stability "
                f"rule{easy}.{_learned_sentence(learned, full_learned)}{_networks_sentence(cv)}", ""]
    rl = load("bc_vs_rl_frames3d")
    fe = load("feasibility_frames3d")
    lines = [x for x in (_rl_line(rl) if rl and rl.get("jobs") else None,
                         _feasibility_line(fe) if fe else None) if x]
    out += [*lines, ""] if lines else []
