"""The Markdown and the figures of :mod:`benchmarks.sequence_prediction`'s result (built from the result
alone: the committed ``sequence_prediction*.md`` can be rebuilt from its ``.json``)."""

from __future__ import annotations

import numpy as np

from benchmarks import _common as C

__all__ = ["report", "markdown", "figures", "at_size"]


def report(args, res: dict) -> tuple[str, dict] | None:
    """The Markdown and the figures of a result (None, said on stdout, when no fold has a result yet)."""
    if not res["per_fold"]:
        print("no fold results to report")
        return None
    return markdown(args, res), figures(res)


def markdown(args, res: dict) -> str:
    """The Markdown of a result with at least one fold (``args``: the run's arguments)."""
    by_id = {p["id"]: (name, p) for name, p in res["planners"].items()}
    md = ["## Sequence prediction (thesis Sec. 5.3.1)\n", _describe(args, res) + "\n"]
    if "network" in by_id:
        md += _network_section(res, *by_id["network"])
    if "network_validated" in by_id:
        md += _validated_section(args, *by_id["network_validated"])
    vids = [pid for pid in ("network_min_validity", "validity") if pid in by_id]
    if vids:
        md += _validity_section(res, by_id, vids)
    return "\n".join(md)


def _describe(args, res: dict) -> str:
    """The one-paragraph description of what was run."""
    pf = res["per_fold"]
    sizes = ", ".join(f"{c} of {n} parts" for n, c in res["num_by_size"].items())
    folds = ", ".join(str(f["fold"]) for f in pf)
    split = "; ".join(f"fold {f['fold']}: {f['num_train']} training / {f['num_test']} test assemblies" for f in pf)
    trained = [f for f in pf if f["network_source"] == "trained"]
    loaded = [f for f in pf if f["network_source"] != "trained"]
    nets = []
    if trained:
        nets.append(f"trained here for at most {_n(args.epochs, 'epoch')} (early-stopping patience {args.patience}; "
                    f"epochs run: {', '.join(str(f['epochs_run']) for f in trained)})")
    if loaded:
        where = ", ".join("`" + f["network_source"] + "`" for f in loaded)
        nets.append(f"loaded from {where} (trained for at most "
                    f"{', '.join(C.fmt(f['max_epochs']) for f in loaded)} epochs, patience "
                    f"{', '.join(C.fmt(f['patience']) for f in loaded)}; epochs run: "
                    f"{', '.join(str(f['epochs_run']) for f in loaded)})")
    text = (f"{args.folds}-fold cross-validation (seed {args.seed}) over the {res['num_feasible_used']} feasible "
            f"assemblies used of `{args.dataset}`" + (f" (a seeded subset of at most {args.max_assemblies})" if args.max_assemblies
                                                 else "") +
            f" ({sizes}); evaluated fold(s) {folds} of {args.folds} ({split}). Network: the {args.variant} network"
            + (" with permuted ids" if args.permute_ids else "") +
            f" ({pf[0]['parameters']:,} parameters), {' and '.join(nets)}. ")
    if args.validity:
        text += (f"Learned validity model: fitted per fold to the training assemblies' validity tables "
                 f"({_n(args.validity_epochs, 'epoch')}, at least {args.validity_min_steps} optimiser steps). ")
    replay = ("through AssemblySeq-v0 (MuJoCo)" if args.replay == "env"
              else "through the record's validity table (the env's pure core)")
    text += (f"Planner: Algorithm 1, every complete sequence returned, threshold per head as listed; the "
             f"top-ranked sequence is replayed {replay}. Values are mean ± std over the evaluated folds.")
    return text


def _n(k, word: str) -> str:
    return f"{k} {word}" + ("" if k == 1 else "s")


def at_size(d: dict, n: int) -> dict:
    """The entry of size ``n`` of a per-size dict, whether its keys are ints (fresh) or strings (read back)."""
    return d.get(n, d.get(str(n), {}))


def _cell(values, nd: int = 3) -> str:
    """``mean ± std`` over folds, marked when every fold is perfect."""
    return C.pm(values, nd) + C.perfect_mark(values)


def _network_section(res: dict, name: str, p: dict) -> list[str]:
    """The model-only network planner: per size, step and sequence AUC, P@k, replay, plan time."""
    md = []
    sizes = sorted(int(n) for n in p["by_size"])
    headers = ["parts", "assemblies", "step AUC", "seq AUC", "thesis seq AUC", "P@1", "P@2", "P@3", "P@5",
               "P@10", "top-1 replay", "plan ms (median)"]
    rows = []
    for n in sizes:
        d = at_size(p["by_size"], n)
        rows.append([n, d["num_assemblies"], C.pm(d["step_auc"]), _cell(d["seq_auc"]), C.THESIS_SEQ_AUC.get(n),
                     *(C.pm(at_size(d["p_at_k"], k)) for k in (1, 2, 3, 5, 10)), _cell(d["replay_success"]),
                     C.pm(d["plan_ms_median"], 1)])
    md.append(f"### {name} (threshold {p['threshold']}; model-only, thesis Algorithm 1)\n")
    md.append(C.md_table(headers, rows))
    md.append(f"\nMacro seq AUC {_cell(p['seq_auc_macro'])}, step AUC {C.pm(p['step_auc_macro'])}; top-ranked "
              f"sequence replayed successfully for {_cell(p['replay_success'])} of the held-out assemblies. "
              f"Training {C.pm([f['train_seconds'] for f in res['per_fold']], 0)} s per fold.")
    if "†" in md[-1] or "†" in md[-2]:
        md.append("\n" + C.perfect_footnote("network"))
    md.append("")
    return md


def _validated_section(args, name: str, p: dict) -> list[str]:
    """The network pruned by the simulator's table: replay and plan time per size."""
    md = []
    # (no AUC here: with pruning every retrieved sequence is valid, so the AUC would be the recall alone)
    rows = [[n, _cell(at_size(p["by_size"], n)["replay_success"]), C.pm(at_size(p["by_size"], n)["plan_ms_median"], 1)]
            for n in sorted(int(x) for x in p["by_size"])]
    md.append(f"### {name} (threshold {p['threshold']}"
              + (f", fallback thresholds {args.fallback}" if args.fallback else "") + ")\n")
    md.append(C.md_table(["parts", "top-1 replay", "plan ms (median)"], rows))
    md.append(f"\nTop-ranked sequence replayed successfully for {_cell(p['replay_success'])} of the held-out "
              "assemblies. The table is the record's stored one; plan times exclude building it (one MuJoCo "
              "check per grasp variant and part pair, see benchmarks/env_throughput.py).")
    if "†" in md[-1] or "†" in md[-2]:
        md.append("\n" + C.perfect_footnote("table"))
    md.append("")
    return md


def _validity_section(res: dict, by_id: dict, vids: list[str]) -> list[str]:
    """The planners of the learned validity model: per size, their AUC, P@1, replay, plan time."""
    md = []
    sizes = sorted({int(n) for pid in vids for n in by_id[pid][1]["by_size"]})
    headers = ["parts"]
    for pid in vids:
        short = "network + validity" if pid == "network_min_validity" else "validity alone"
        headers += [f"seq AUC ({short})", f"P@1 ({short})", f"top-1 replay ({short})", f"plan ms ({short})"]
    rows = []
    for n in sizes:
        row = [n]
        for pid in vids:
            d = at_size(by_id[pid][1]["by_size"], n)
            row += [_cell(d.get("seq_auc", [])), C.pm(at_size(d.get("p_at_k", {}), 1)),
                    _cell(d.get("replay_success", [])), C.pm(d.get("plan_ms_median", []), 1)]
        rows.append(row)
    fact = ", ".join(f"{f['validity_fact_error']:.1e}" for f in res["per_fold"] if "validity_fact_error" in f)
    state = ", ".join(f"{f['validity_state_error']:.1e}" for f in res["per_fold"] if "validity_state_error" in f)
    fit = C.pm([f["validity_fit_seconds"] for f in res["per_fold"] if "validity_fit_seconds" in f], 0)
    md.append("### Learned validity model (model-only; not in the thesis)\n")
    md.append("A `ValidityModel` fitted per fold to the training assemblies' validity tables "
              f"({fit} s per fold) predicts reachability and pairwise collisions from the part poses. Planners: "
              + "; ".join(f"**{by_id[pid][0]}** at threshold {by_id[pid][1]['threshold']}" for pid in vids)
              + f". Error of the thresholded model on the held-out assemblies' tables, per fact: {fact}; "
              f"per state (every state, every part): {state} (per fold).\n")
    md.append(C.md_table(headers, rows))
    md.append("")
    for pid in vids:
        name, p = by_id[pid]
        md.append(f"{name}: macro seq AUC {_cell(p['seq_auc_macro'])}, top-ranked sequence replayed "
                  f"successfully for {_cell(p['replay_success'])} of the held-out assemblies.\n")
    if any("†" in x for x in md[-2 - len(vids):]):  # the table and the lines under it
        md.append(C.perfect_footnote("validity") + "\n")
    return md


def figures(res: dict) -> dict:
    """The PR curves of every planner per size and the first planner's P@k."""
    plt = C.plt()
    figs = {}
    names = [name for name in res["planners"] if name in res["curves"]]
    if not names:
        return figs
    sizes = sorted({int(n) for name in names for n in res["curves"][name]})
    fig1, ax = plt.subplots(1, len(sizes), figsize=(3.2 * len(sizes), 3.2), squeeze=False)
    styles = ["-", "--", ":"]
    for j, n in enumerate(sizes):
        a = ax[0, j]
        for s, name in enumerate(names):
            for f, (prec, rec) in enumerate(at_size(res["curves"][name], n)):
                a.step(rec, prec, where="post", alpha=0.8, linestyle=styles[s % 3], color=f"C{s}",
                       label=name if (j == 0 and f == 0) else None)
        a.set_title(f"A{n}")
        a.set_xlabel("IR recall")
        a.set_ylim(0, 1.02)
        a.set_xlim(0, 1.02)
    ax[0, 0].set_ylabel("IR precision")
    fig1.legend(loc="lower center", ncol=max(1, len(names)), fontsize=8, bbox_to_anchor=(0.5, -0.08))
    fig1.tight_layout()
    figs["pr_curves.png"] = fig1
    fig2, a2 = plt.subplots(figsize=(6.5, 3.2))
    p = res["planners"][names[0]]
    psizes = sorted(int(n) for n in p["by_size"])
    width = 0.8 / max(len(psizes), 1)
    for j, n in enumerate(psizes):
        got = [[x for x in at_size(at_size(p["by_size"], n)["p_at_k"], k) if x is not None] for k in range(1, 11)]
        vals = [float(np.mean(v)) if v else np.nan for v in got]
        a2.bar(np.arange(1, 11) + (j - len(psizes) / 2) * width, vals, width, label=f"A{n}")
    a2.set_title(names[0], fontsize=9)
    a2.set_xlabel("k")
    a2.set_ylabel("Precision@k")
    a2.set_ylim(0, 1.05)
    a2.legend(ncol=5, fontsize=8)
    fig2.tight_layout()
    figs["p_at_k.png"] = fig2
    return figs
