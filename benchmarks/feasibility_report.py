"""The Markdown and the figures of :mod:`benchmarks.feasibility`'s result.

:func:`markdown` needs only what the result file keeps (AUCs, rates, counts), so the committed
``feasibility.md`` can be rebuilt from ``feasibility.json``; :func:`figures` also needs the per-assembly
scores, the flows' log-likelihood terms and the t-SNE points that stay in the job caches.
"""

from __future__ import annotations

import numpy as np

from benchmarks import _common as C

__all__ = ["THESIS_TABLE_5_2", "markdown", "figures", "report"]

THESIS_TABLE_5_2 = {  # ROC AUC on balanced A_5 / A_6 test sets (thesis Table 5.2)
    "set_size[binary, thesis]": (0.96, 0.98),
    "flow[latent, thesis]": (0.85, 0.83),
    "ocsvm[latent, thesis]": (0.74, 0.59),
    "set_size[single, thesis]": (0.61, 0.57),
}


def report(results: dict, args) -> tuple[str, dict]:
    """The Markdown and the figures (file suffix -> matplotlib figure) of a full result."""
    return markdown(results, args), figures(results, args)


def markdown(results: dict, args) -> str:
    """The Markdown of a result (``args``: ``test_sizes`` and ``per_class`` are read)."""
    lines = _auc_tables(results, args) + _threshold_table(results) + _kind_table(results) + _wrapper_table(results)
    if results.get("not_run"):
        lines += [f"Not run in this result (time budget of the session): {', '.join(results['not_run'])}.", ""]
    return "\n".join(lines)


def _auc_tables(results: dict, args) -> list[str]:
    sizes = [str(n) for n in args.test_sizes]
    lines = ["### ROC AUC on balanced test sets (thesis Table 5.2, Fig. 5.7-5.8)", ""]
    for tr, per in results["by_train_size"].items():
        lines += [f"Fitted on {tr}-part assemblies (feasible only, except `binary`); test sets of "
                  f"{args.per_class} feasible + {args.per_class} infeasible assemblies per size:", ""]
        rows = []
        for s in results["scorers"]:
            thesis = THESIS_TABLE_5_2.get(s)
            tcol = "-" if thesis is None or tr not in ("5", "6") else f"{thesis[0 if tr == '5' else 1]:.2f}"
            if per.get(s) is None:
                rows.append([f"`{s}`", *["not run" for _ in sizes], tcol])
                continue
            a = per[s]["by_test_size"]
            rows.append([f"`{s}`", *[C.fmt(a[n]["roc_auc"]) + (" (in-size)" if n == tr else "") for n in sizes], tcol])
        lines += [C.md_table(["scorer", *[f"{n} parts" for n in sizes], f"thesis ({tr} parts)"], rows), ""]
    return lines


def _threshold_table(results: dict) -> list[str]:
    lines = ["### Thresholds: from feasible data only (quantile rule) vs the thesis's mixed validation set", "",
             "In-size test sets; `kept` = feasible assemblies kept, `rejected` = infeasible assemblies rejected.", ""]
    rows = []
    for tr, per in results["by_train_size"].items():
        for s in results["scorers"]:
            t = (per.get(s) or {}).get("by_test_size", {}).get(tr)
            if t is None:
                continue
            q, m = t["quantile"], t["mixed"]
            rows.append([tr, f"`{s}`", C.fmt(q["feasible_kept"]), C.fmt(q["infeasible_rejected"]),
                         C.fmt(m["feasible_kept"]), C.fmt(m["infeasible_rejected"])])
    return lines + [C.md_table(["train size", "scorer", "quantile: kept", "quantile: rejected", "mixed: kept",
                                "mixed: rejected"], rows), ""]


def _kind_table(results: dict) -> list[str]:
    bk = results.get("by_kind") or {}
    if not bk:
        return []
    lines = ["### ROC AUC by kind of infeasibility (in-size test sets)", "",
             "Each column: the feasible test assemblies against only the infeasible ones of that kind "
             "(`experts.explain_infeasible` on the stored validity tables): an *ordering conflict* has every "
             "part reachable but no order completes it; an *unreachable part* has a part no grasp reaches.", ""]
    kinds = sorted({k for v in bk.values() for k in v["infeasible_by_kind"]})
    rows = [[tr, f"`{s}`", *[C.fmt(a.get(k)) for k in kinds]] for tr, v in bk.items() for s, a in v["roc_auc"].items()]
    counts = "; ".join(f"{tr} parts: " + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in v["infeasible_by_kind"].items())
                       for tr, v in bk.items())
    return lines + [C.md_table(["train size", "scorer", *[k.replace("_", " ") for k in kinds]], rows), "",
                    f"Infeasible test assemblies by kind: {counts}.", ""]


def _wrapper_table(results: dict) -> list[str]:
    w = results.get("wrapper")
    if not w:
        return []
    rows = [[f"`{s}`", f"{r['infeasible_rejected']:.1%} of {r['infeasible']}",
             f"{r['feasible_rejected']:.1%} of {r['feasible']}", f"{r['cpu_ms_mean']:.2f}",
             f"{r['latency_ms_median']:.2f} / {r['latency_ms_p90']:.2f}", C.fmt(r.get("load_average_1min"), 1)]
            for s, r in w["by_scorer"].items()]
    return ["### `FeasibilityFilter` on natural episodes (3-7 parts, thresholds from feasible data only)", "",
            C.md_table(["scorer", "infeasible rejected", "feasible wrongly rejected",
                        "CPU ms per assembly (one thread)", "wall ms median / p90", "load average"], rows),
            "", "Scoring time is the process's CPU time per assembly on one torch thread; the wall time "
            "depends on what else the machine runs (the load average next to it).", ""]


def figures(results: dict, args) -> dict:
    """ROC curves (thesis Fig. 5.7), transfer (Fig. 5.8), the flows' log-likelihood terms (Fig. 5.15) and
    the t-SNE of the thesis network's latents, from a result that still holds the per-assembly scores."""
    pyplot = C.plt()
    figs = {"roc.png": _roc_figure(pyplot, results), "transfer.png": _transfer_figure(pyplot, results, args)}
    ll = _ll_figure(pyplot, results)
    if ll is not None:
        figs["ll_parts.png"] = ll
    if results.get("tsne"):
        figs["tsne.png"] = _tsne_figure(pyplot, results["tsne"], next(iter(results["by_train_size"])))
    return figs


def _roc_figure(pyplot, results: dict):
    from sklearn.metrics import roc_curve

    trs = list(results["by_train_size"])
    fig, axes = pyplot.subplots(1, len(trs), figsize=(5.5 * len(trs), 4.5), squeeze=False)
    for ax, tr in zip(axes[0], trs, strict=True):
        for s in results["scorers"]:
            t = (results["by_train_size"][tr].get(s) or {}).get("by_test_size", {}).get(tr)
            if t is None:
                continue
            fpr, tpr, _ = roc_curve(t["labels"], t["scores"])
            ax.plot(fpr, tpr, label=f"{s} ({t['roc_auc']:.3f})")
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        ax.set(title=f"fitted and tested on {tr} parts", xlabel="false positive rate", ylabel="true positive rate")
        ax.legend(fontsize=6)
    return fig


def _transfer_figure(pyplot, results: dict, args):
    scorers, sizes = results["scorers"], [str(n) for n in args.test_sizes]
    trs = list(results["by_train_size"])
    fig, axes = pyplot.subplots(1, len(trs), figsize=(5.5 * len(trs), 4), squeeze=False)
    for ax, tr in zip(axes[0], trs, strict=True):
        width = 0.8 / len(scorers)
        for k, s in enumerate(scorers):
            if results["by_train_size"][tr].get(s) is None:
                continue
            a = results["by_train_size"][tr][s]["by_test_size"]
            ax.bar(np.arange(len(sizes)) + k * width, [a[n]["roc_auc"] for n in sizes], width, label=s)
        ax.set_xticks(np.arange(len(sizes)) + 0.4 - width / 2, [f"{n} parts" for n in sizes])
        ax.set(title=f"fitted on {tr} parts", ylabel="ROC AUC", ylim=(0.4, 1.0))
        ax.legend(fontsize=5)
    return fig


def _ll_figure(pyplot, results: dict):
    tr0 = next(iter(results["by_train_size"]))
    per = results["by_train_size"][tr0]
    flows = [s for s in results["scorers"] if s.startswith("flow") and (per.get(s) or {}).get("ll_parts")]
    if not flows:
        return None
    fig, axes = pyplot.subplots(len(flows), 3, figsize=(12, 3 * len(flows)), squeeze=False)
    for row, s in zip(axes, flows, strict=True):
        y = np.array(per[s]["by_test_size"][tr0]["labels"], bool)
        for ax, part in zip(row, ("total", "base", "logdet"), strict=True):
            v = np.array(per[s]["ll_parts"][part])
            lo, hi = np.percentile(v, [1, 99])
            bins = np.linspace(lo, hi, 40)
            ax.hist(v[y], bins, alpha=0.6, density=True, label="feasible")
            ax.hist(v[~y], bins, alpha=0.6, density=True, label="infeasible")
            ax.set(title=f"{s}: {part}", xlabel="nats")
        row[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _tsne_figure(pyplot, t: dict, tr0: str):
    xy = np.array(t["xy"])
    fig, axes = pyplot.subplots(1, 2, figsize=(11, 4.5))
    sc = axes[0].scatter(xy[:, 0], xy[:, 1], c=t["size"], s=4, cmap="viridis")
    fig.colorbar(sc, ax=axes[0], label="parts")
    feas = np.array(t["feasible"], bool)
    axes[1].scatter(xy[feas, 0], xy[feas, 1], s=4, label="feasible")
    axes[1].scatter(xy[~feas, 0], xy[~feas, 1], s=4, label="infeasible")
    axes[1].legend()
    axes[0].set_title(f"thesis-network latents (fitted on {tr0} parts) by size")
    axes[1].set_title("by class")
    return fig
