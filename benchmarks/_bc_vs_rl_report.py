"""The report of :mod:`benchmarks.bc_vs_rl`: its Markdown tables and figures, a function of the result alone
(the committed ``bc_vs_rl*.json`` re-renders to the committed Markdown)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from benchmarks import _common as C
from benchmarks._bc_vs_rl_jobs import NATURAL_ARMS, RL_ARMS

if TYPE_CHECKING:
    from benchmarks._bc_vs_rl_args import Args

__all__ = ["LABELS", "figures", "report", "steps_to_reach"]

LABELS = {
    "expert": "expert (ceiling)", "masked_random": "masked-random",
    "maskable_ppo_graph": "MaskablePPO + graph", "maskable_ppo_graph_bc": "MaskablePPO + graph, from BC",
    "ppo_graph": "PPO + graph", "dqn_graph": "DQN + graph", "maskable_ppo_mlp": "MaskablePPO + MLP",
    "ppo_mlp": "PPO + MLP", "dqn_mlp": "DQN + MLP",
}
"""Job name -> the agent's name in the tables and plots (BC rows are named by their demonstrations)."""


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def steps_to_reach(curve: list[dict], target: float) -> int | None:
    """The first env-step count at which the held-out success reached ``target`` (None: never)."""
    for p in curve:
        if p["success_rate"] >= target:
            return int(p["timesteps"])
    return None


def _bc_reference(jobs: dict) -> tuple[str, dict] | None:
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    return (bcs[-1][1], jobs[bcs[-1][1]]) if bcs else None


def report(args: Args, res: dict) -> str:
    """The Markdown of a result: the held-out set, success of every agent overall and per size, BC against the
    number of demonstrations, and the natural-mix section when its jobs ran."""
    jobs = res["jobs"]
    sizes = sorted(int(n) for n in res["test_by_size"])
    ref = _bc_reference(jobs)
    md = [f"Held-out set: {res['test_assemblies']} feasible assemblies of 3-7 parts of `{res['dataset']}` (per size: "
          + ", ".join(f"{n}: {c}" for n, c in sorted(res["test_by_size"].items(), key=lambda t: int(t[0])))
          + f"), robot {res['robot']}; RL and BC train on the other {res['train_assemblies']:,} feasible assemblies "
          f"(RL: episodes drawn from them with their stored tables). Every evaluation is one episode per held-out "
          f"assembly in `AssemblySeq-v0`. *Greedy*: the most probable action (MaskablePPO and masked BC among the "
          f"valid ones); *with search*: `agents.SearchAgent`, the policy's probabilities ordering a depth-first "
          f"search pruned by the env's validity table, {args.search_budget_ms:g} ms per episode for every agent. "
          "Training times, steps/s and the equal-time search ran single-threaded on a shared 2-core machine "
          "(other jobs beside them): wall-clock figures are upper bounds.",
          *(["", f"The jobs were computed beforehand by processes running this script with `--only <jobs>` and the "
                 f"same other options (see the script's docstring), and read back from `{args.out}/jobs/`."]
            if args.report_only else []),
          "", "### Success on held-out feasible assemblies", "", _success_table(args, jobs, ref), "",
          "BC rows: the same compact graph network as the RL graph extractor (`agents.rl.rl_network_config()`), "
          f"behaviour-cloned for at most {args.bc_epochs} epochs; *env steps to reach*: MaskablePPO rows against "
          "masked BC greedy, PPO and DQN (no mask) against BC greedy without the mask, the largest BC; "
          "learning-curve resolution: "
          f"{args.curve_points} points of {args.curve_episodes} held-out assemblies.", "",
          "### Greedy success per assembly size", "",
          C.md_table(["agent", *[f"A{n}" for n in sizes]],
                     [[_label(k, jobs[k]), *[_pct(_by_size(jobs[k], n).get("success_rate")) for n in sizes]]
                      for k in _order(jobs)])]
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    if bcs:
        md += ["", "### BC against the number of demonstrations", "", C.md_table(
            ["demonstrations (assemblies)", "training states", "training time", "greedy (masked)", "greedy (no mask)",
             f"with search, {args.search_budget_ms:g} ms", f"with search, {args.search_budget_long_ms:g} ms"],
            [[f"{d:,}", f"{jobs[k]['train_states']:,}", f"{jobs[k]['train_seconds']:.0f} s",
              _pct(jobs[k]["greedy"]["success_rate"]), _pct(jobs[k]["greedy_unmasked"]["success_rate"]),
              _pct(jobs[k]["search"]["success_rate"]), _pct(jobs[k].get("search_long", {}).get("success_rate"))]
             for d, k in bcs])]
    if any(k in jobs for k in NATURAL_ARMS):
        md += _natural_section(args, jobs)
    return "\n".join(md) + "\n"


def _order(jobs: dict) -> list[str]:
    """The jobs present, in the tables' row order."""
    order = ["expert", "masked_random", *[k for k in jobs if k.startswith("bc_")], *RL_ARMS]
    return [k for k in order if k in jobs]


def _label(k: str, v: dict) -> str:
    return LABELS.get(k, f"BC, {v.get('demos')} demos" if k.startswith("bc_") else k)


def _by_size(v: dict, n: int) -> dict:
    bs = v["greedy"]["by_size"]
    return bs.get(str(n), bs.get(n, {}))


def _success_table(args: Args, jobs: dict, ref: tuple[str, dict] | None) -> str:
    """The table of greedy and with-search success of every agent (BC also without the mask)."""
    ref_masked = ref[1]["greedy"]["success_rate"] if ref else None
    ref_unmasked = ref[1]["greedy_unmasked"]["success_rate"] if ref else None
    rows = []
    for k in _order(jobs):
        v = jobs[k]
        g = v["greedy"]
        reach = "-"
        if "curve" in v and ref:
            target = ref_masked if v.get("algo") == "maskable_ppo" else ref_unmasked
            s = steps_to_reach(v["curve"], target)
            best = max(p["success_rate"] for p in v["curve"])
            reach = (f"{s:,} (BC {_pct(target)})" if s is not None
                     else f"not reached (BC {_pct(target)}; best {_pct(best)})")
        rows.append([_label(k, v), f"{v['timesteps']:,}" if "timesteps" in v else "-",
                     f"{v.get('train_seconds', 0):.0f} s" if "train_seconds" in v else "-",
                     _pct(g["success_rate"]), _pct(g["dead_end_rate"]), _pct(g["invalid_rate"]),
                     _pct(v["search"]["success_rate"]) if "search" in v else "-",
                     _pct(v["search_long"]["success_rate"]) if "search_long" in v else "-", reach,
                     f"{v['steps_per_s']:.0f}" if "steps_per_s" in v else "-"])
        if k.startswith("bc_"):
            gu = v["greedy_unmasked"]
            rows.append([f"{_label(k, v)}, greedy without the mask", "-", "-", _pct(gu["success_rate"]),
                         _pct(gu["dead_end_rate"]), _pct(gu["invalid_rate"]), "-", "-", "-", "-"])
    return C.md_table(["agent", "env steps", "training time", "greedy success", "dead end", "invalid",
                       f"with search, {args.search_budget_ms:g} ms", f"with search, {args.search_budget_long_ms:g} ms",
                       "env steps to reach BC greedy success", "steps/s"], rows)


def _natural_section(args: Args, jobs: dict) -> list[str]:
    """The natural-mix section: training with and without the FeasibilityFilter."""
    md = ["", "### Natural mix, with and without the FeasibilityFilter (MaskablePPO + MLP)", ""]
    any_nat = jobs.get("natural_filter") or jobs.get("natural_nofilter")
    nf = any_nat.get("scorer_on_held_out") or any_nat.get("filter") or {}
    fit = f" in {nf['fit_seconds']:.0f} s" if nf.get("fit_seconds") else ""
    md.append(f"Generated natural mix ({args.natural_pool:,} training and {any_nat['held_out']} held-out "
              f"assemblies; feasible: {_pct(any_nat['train_feasible_fraction'])} of training, "
              f"{_pct(any_nat['held_out_feasible_fraction'])} of held-out, which bounds the held-out success). "
              + (f"Filter: `asp_gym.wrappers.FeasibilityFilter` with the default scorer of `agents.fit_feasibility` "
                 f"(`{nf.get('method')}`, threshold {nf.get('threshold'):.3g}), fitted on "
                 f"{args.feasibility_records:,} feasible dataset records{fit}; on the held-out pool it keeps "
                 f"{_pct(nf.get('held_out_feasible_kept'))} of the feasible and rejects "
                 f"{_pct(nf.get('held_out_infeasible_rejected'))} of the infeasible assemblies." if nf else ""))
    arms = [n for n in NATURAL_ARMS if n in jobs]
    rows = []
    for n in arms:
        v = jobs[n]
        per_k = 1000.0 * v.get("train_successes", 0) / max(v["timesteps"], 1)
        acc = v.get("greedy_filter_accepted") or {}
        rows.append(["filtered" if n == "natural_filter" else "all", f"{v['timesteps']:,}",
                     f"{v.get('train_episodes', 0):,}", f"{per_k:.1f}", _pct(v["curve"][-1]["success_rate"]),
                     _pct(v["greedy_feasible_only"]["success_rate"]), _pct(acc.get("success_rate"))])
    curves = {n: {p["timesteps"]: p["success_rate"] for p in jobs[n]["curve"]} for n in arms}
    md += ["", C.md_table(["trained on", "env steps", "training episodes",
                           "successful training episodes per 1,000 env steps", "held-out success (all)",
                           "held-out success (feasible ones)", "held-out success (the ones the filter accepts)"], rows),
           "", "Held-out success (all natural-mix assemblies, infeasible ones count as failures) along training:", "",
           C.md_table(["env steps", *[n.replace("natural_", "") for n in arms]],
                      [[f"{t:,}", *[_pct(c.get(t)) for c in curves.values()]]
                       for t in sorted({t for c in curves.values() for t in c})]),
           "", "`nofilter` trains on every generated assembly; `filter` on those the FeasibilityFilter lets through "
           "(rejected draws are resampled), so fewer of its env steps go to assemblies no order completes."]
    return md


def figures(res: dict) -> dict:
    """The figures of a result by file suffix: the RL learning curves, BC against the number of
    demonstrations (with two or more BC sizes), the natural-mix curves."""
    plt = C.plt()
    jobs = res["jobs"]
    out = {}
    arms = [k for k in RL_ARMS if k in jobs]
    if arms:
        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        for k in arms:
            c = jobs[k]["curve"]
            t = [p["timesteps"] for p in c]
            ax[0].plot(t, [p["success_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
            ax[1].plot([p["train_seconds"] for p in c], [p["success_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
            ax[2].plot(t, [p["dead_end_rate"] for p in c], marker="o", ms=3, label=LABELS[k])
        ref = _bc_reference(jobs)
        for a in ax[:2]:
            if ref:
                a.axhline(ref[1]["greedy"]["success_rate"], color="k", ls="--", lw=0.8, label=f"BC greedy ({ref[1]['demos']} demos)")
            if "masked_random" in jobs:
                a.axhline(jobs["masked_random"]["greedy"]["success_rate"], color="grey", ls=":", lw=0.8, label="masked-random")
        ax[0].set(xlabel="env steps", ylabel="held-out greedy success", ylim=(0, 1.02), xlim=(0, None))
        ax[1].set(xlabel="training wall-clock [s]", ylabel="held-out greedy success", ylim=(0, 1.02))
        ax[2].set(xlabel="env steps", ylabel="held-out dead-end rate", ylim=(0, 1.02), xlim=(0, None))
        for a in (ax[0], ax[2]):
            a.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _: f"{x / 1000:g}k"))
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        out["curves.png"] = fig
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    if len(bcs) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        d = [x for x, _ in bcs]
        for key, label in (("greedy", "greedy (masked)"), ("greedy_unmasked", "greedy (no mask)"), ("search", "with search")):
            ax.plot(d, [jobs[k][key]["success_rate"] for _, k in bcs], marker="o", label=label)
        ax.set(xscale="log", xlabel="demonstrations (assemblies)", ylabel="held-out success", ylim=(0, 1.02),
               title="BC against the number of demonstrations")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out["bc_demos.png"] = fig
    nat = [k for k in NATURAL_ARMS if k in jobs]
    if nat:
        fig, ax = plt.subplots(figsize=(5, 3.6))
        for k in nat:
            c = jobs[k]["curve"]
            ax.plot([p["timesteps"] for p in c], [p["success_rate"] for p in c], marker="o", label=k.replace("natural_", ""))
        ax.axhline(jobs[nat[0]]["held_out_feasible_fraction"], color="grey", ls=":", label="feasible fraction (ceiling)")
        ax.set(xlabel="env steps", ylabel="held-out success, natural mix", ylim=(0, 1.02),
               title="MaskablePPO + MLP, FeasibilityFilter")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out["natural.png"] = fig
    return out

