"""Write the results sections of README.md and benchmarks/README.md from the committed result files.

Every figure in the two READMEs comes from a file in ``benchmarks/results/`` that a benchmark script
wrote; this script copies them in, between ``<!-- results:begin ... -->`` / ``<!-- results:end -->``
markers, so no figure is typed by hand. ``--check`` exits with status 1 when a README is out of date
(a test runs it)::

    .venv/bin/python -m benchmarks.summarize            # rewrite the sections
    .venv/bin/python -m benchmarks.summarize --check    # fail if they differ from the result files
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

from asp_gym.files import atomic_write

try:
    from benchmarks._common import md_table
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/summarize.py: run it from the repository root as "
                     "`python -m benchmarks.summarize`") from None

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BEGIN = "<!-- results:begin (written by benchmarks/summarize.py from benchmarks/results/*.json; do not edit) -->"
END = "<!-- results:end -->"

THESIS_SEQ_AUC = {5: 0.96, 6: 0.93, 7: 0.97}
"""Thesis Fig. 5.3: complete-sequence AUC of its network (4-fold CV, its own simulator and data)."""

SECTIONS = [
    ("default_planner", "What `agents.train_bc` gives with its defaults"),
    ("sequence_prediction", "Sequence prediction on the 20k dataset: relational network and learned validity model"),
    ("sequence_prediction_thesis", "Sequence prediction on the 20k dataset: the thesis network"),
    ("ablations", "Ablations: what makes the thesis network learn; positional encodings"),
    ("planning_time", "Planning time per assembly size"),
    ("feasibility", "Feasibility prediction: scorers, transfer across sizes, the FeasibilityFilter"),
    ("feasibility_binary", "Feasibility prediction: the binary set-size baseline under other training choices"),
    ("explain_agreement", "Explanations of infeasibility against the exact expert"),
    ("knowledge_transfer", "Knowledge transfer across assembly sizes"),
    ("env_throughput", "Environment throughput and constraint statistics"),
    ("expert_throughput", "Expert labelling throughput"),
    ("generation_backends", "Dataset generation on Ray and on local processes"),
    ("bc_vs_rl", "Imitation versus RL on one env: BC and the RL baselines on held-out assemblies"),
    ("bc_vs_rl_long", "Imitation versus RL: a longer MaskablePPO + graph extractor run"),
    ("episode_throughput", "Episode throughput with stored validity tables"),
    ("stability_settle", "3D level: analytic stability against the MuJoCo settle test"),
    ("pairwise_gap", "3D level: the pairwise gap per level and size"),
    ("frames3d_difficulty", "3D level: difficulty per size"),
    ("frames3d_expert", "3D level: the exact expert against brute force, every sequence replayed"),
    ("frames3d_speed", "3D level: speed of tables, labelling and steps"),
]
"""(result name, heading) of the per-script sections of benchmarks/README.md, in order."""


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _f(x, nd: int = 3, pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    return f"{100 * x:.{max(nd - 2, 0)}f}%" if pct else f"{x:.{nd}f}"


def _src(name: str) -> str:
    return f"[{name}.json](benchmarks/results/{name}.json)"


# ------------------------------------------------------------------------------------------ README
def _glance_sequence(rows: list[list[str]]) -> None:
    sp, th = _load("sequence_prediction"), _load("sequence_prediction_thesis")
    rows.append(["the thesis's network, as the thesis reports it (4-fold CV on its own simulator and data)", "≈52k",
                 *[_f(THESIS_SEQ_AUC.get(n), 2) for n in range(3, 8)], "-", "\"a few seconds\"", "the thesis, Fig. 5.3"])
    for res, name in ((th, "sequence_prediction_thesis"), (sp, "sequence_prediction")):
        if res is None:
            continue
        for model in res.get("models", []):
            auc = model["seq_auc_by_size"]
            rows.append([model["label"], f"{model['parameters']:,}" if model.get("parameters") else "-",
                         *[_f(auc.get(str(n))) for n in range(3, 8)], _f(model["replay_success"], 4, pct=True),
                         _f(model.get("plan_ms_median_7"), 1) + " ms", _src(name)])


def _split_text(res: dict | None) -> str:
    if not res or not res.get("per_fold"):
        return ""
    f = res["per_fold"][0]
    return (f"`{res['dataset']}`, fold {f['fold']} of a {res['folds']}-fold split: {f['num_train']:,} training and "
            f"{f['num_test']:,} held-out feasible assemblies of 3-7 parts")


def readme_section() -> str:
    out = []
    rows: list[list[str]] = []
    _glance_sequence(rows)
    if rows:
        split = _split_text(_load("sequence_prediction"))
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
    dp = _load("default_planner")
    if dp:
        out += ["**What a new user gets**: `agents.train_bc(records, epochs=15, seed=0)` and nothing else, on "
                f"{dp['runs'][0]['train_assemblies']:,} freshly generated feasible assemblies, evaluated on the "
                "held-out feasible ones of the same robot:", ""]
        labels = (("default", "defaults: relational network + learned validity model (head validity)"),
                  ("thesis", "`network=\"thesis\", validity=False`"))
        out += [md_table(["robot", "model", "top-1 replay", "episodes with an invalid action (`agents.evaluate`)",
                          "source"],
                         [[r["robot"], label, _f(r[key]["replay_success"], 3, pct=True),
                           _f(r[key]["episodes"]["invalid_rate"], 3, pct=True), _src("default_planner")]
                          for r in dp["runs"] for key, label in labels if key in r]), ""]
    ab = _load("ablations")
    if ab and ab.get("variants"):
        res = ab["variants"]["results"]
        single = {k: v for k, v in res.items() if v["label"].startswith("thesis + ") and v["label"].count(" + ") == 1}
        if "thesis" in res and single and "relational" in res:
            k = max(single, key=lambda k: single[k]["replay_success"])
            out += [f"**The thesis network, understood** ({_src('ablations')}; table in benchmarks/README): the one "
                    f"change that helps it most is *{single[k]['label']}* (top-1 replay "
                    f"{_f(res['thesis']['replay_success'], 3, pct=True)} -> {_f(single[k]['replay_success'], 3, pct=True)}): "
                    "a part cannot see which other parts are placed when the assembled-flag enters only its own "
                    "part node. No single change of that kind comes close to relational attention over the part "
                    f"graph with the flags as inputs ({_f(res['relational']['replay_success'], 3, pct=True)}).", ""]
    _glance_feasibility(out)
    _glance_bc_vs_rl(out)
    _glance_frames3d(out)
    speed = []
    pt = _load("planning_time")
    if pt:
        for n in ("7", "15"):
            if n in pt["by_size"] and "validity" in pt["by_size"][n]:
                d = pt["by_size"][n]["validity"]
                speed.append(f"planning a {n}-part assembly with the learned validity model: median "
                             f"{_f(d['plan_ms_median'], 1)} ms, top-1 replay {_f(d['replay_success'], 3, pct=True)} "
                             f"({_src('planning_time')}; the thesis: \"a few seconds\")")
    et = _load("env_throughput")
    if et:
        speed.append(f"`AssemblySeq-v0` with cached validity tables: {et['steps_per_s_wrapped']:,.0f} steps/s "
                     f"(`gym.make`-wrapped, one core; {_src('env_throughput')})")
    xt = _load("expert_throughput")
    if xt:
        speed.append(f"expert labelling (MuJoCo table + exact search), 3-7 part mix: "
                     f"{xt['mix_3_7']['rate_per_s']:,.0f} assemblies/s per core ({_src('expert_throughput')})")
    if speed:
        out += ["**Speed**:", ""] + [f"* {s}" for s in speed] + [""]
    out.append("Each script's full table, command and plots: [benchmarks/README.md](benchmarks/README.md).")
    return "\n".join(out)


def _glance_feasibility(out: list[str]) -> None:
    fe = _load("feasibility")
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
        aucs = [_f(per[n][s]["by_test_size"][n]["roc_auc"]) if per[n].get(s) else "not run" for n in sizes]
        th = thesis.get(s)
        tcol = " / ".join(f"{v:.2f}" for v in th[: len(sizes)]) if th else "-"
        rows.append([f"`{s}`", *aucs, tcol, _src("feasibility")])
    out.append(md_table(["scorer", *[f"A{n}" for n in sizes], "thesis " + " / ".join(f"A{n}" for n in sizes),
                         "source"], rows))
    def auc_range(net: str) -> str:  # the latent scorers' ROC AUCs of one network, from the figures above
        v = [per[n][sc]["by_test_size"][n]["roc_auc"] for sc in fe["scorers"] if f"[latent, {net}]" in sc
             for n in sizes if per[n].get(sc)]
        return f"ROC AUC {min(v):.2f}-{max(v):.2f}" if v else "not run"

    out += ["", "Why the validity rows are easy: the learned validity model predicts the simulator's own facts "
            "(per-grasp reachability, per-pair collisions; state-independent by construction) from feasible "
            "assemblies, and the score is the best order those predictions allow, so infeasibility follows from "
            f"them. The thesis network's pooled latent separates nothing here ({auc_range('thesis')}; chance is "
            "0.5): like its sequence prediction above, it does not fit this environment, and the relational "
            f"network's latent carries only part of the signal ({auc_range('relational')})."]
    if any("not run" in line for line in out):
        out[-1] += " `not run`: left out of this result for time."
    bk = fe.get("by_kind") or {}
    b, th = "set_size[binary, relational]", thesis.get("set_size[binary, thesis]")
    if th and b in fe["scorers"] and all(b in (bk.get(n) or {}).get("roc_auc", {}) for n in sizes):
        got = [per[n][b]["by_test_size"][n]["roc_auc"] for n in sizes]
        verdict = "is reproduced" if all(g >= t - 0.02 for g, t in zip(got, th, strict=False)) else "is not reproduced"
        kind_auc = {k: " / ".join(_f(bk[n]["roc_auc"][b].get(k)) for n in sizes)
                    for k in ("ordering_conflict", "unreachable_part")}
        share = " / ".join(f"{bk[n]['infeasible_by_kind'].get('unreachable_part', 0)} of "
                           f"{sum(bk[n]['infeasible_by_kind'].values())}" for n in sizes)
        un_ok = all((bk[n]["roc_auc"][b].get("unreachable_part") or 0) >= 0.8 for n in sizes)
        out[-1] += (f" The thesis's binary baseline ({' / '.join(f'{v:.2f}' for v in th[:len(sizes)])}) {verdict} "
                    f"here: trained on infeasible assemblies too, the relational network reaches "
                    f"{' / '.join(_f(g) for g in got)}. It separates the infeasible assemblies with an ordering "
                    f"conflict ({kind_auc['ordering_conflict']}) {'and' if un_ok else 'but not'} those with an unreachable part "
                    f"({kind_auc['unreachable_part']}; {share} infeasible test assemblies), by-kind table in "
                    "[benchmarks/README.md](benchmarks/README.md).")
    w = (fe.get("wrapper") or {}).get("by_scorer", {})
    if w:
        out += ["", "`asp_gym.wrappers.FeasibilityFilter` on natural 3-7-part episodes, thresholds from feasible "
                "data only: " + "; ".join(
                    f"`{s}` rejects {_f(r['infeasible_rejected'], 3, pct=True)} of infeasible and "
                    f"{_f(r['feasible_rejected'], 3, pct=True)} of feasible episodes, "
                    f"{r['cpu_ms_mean']:.1f} ms of CPU per assembly" for s, r in w.items()) + f" ({_src('feasibility')})."]
    out.append("")


def _glance_bc_vs_rl(out: list[str]) -> None:
    res = _load("bc_vs_rl")
    if not res or not res.get("jobs"):
        return
    jobs = res["jobs"]
    labels = {"expert": "expert (ceiling)", "masked_random": "masked-random",
              "maskable_ppo_graph": "MaskablePPO + graph extractor", "maskable_ppo_graph_bc": "MaskablePPO + graph, from BC",
              "ppo_graph": "PPO + graph", "dqn_graph": "DQN + graph", "maskable_ppo_mlp": "MaskablePPO + MLP",
              "ppo_mlp": "PPO + MLP", "dqn_mlp": "DQN + MLP"}
    bcs = sorted((v["demos"], k) for k, v in jobs.items() if k.startswith("bc_"))
    rows = [(k, labels[k]) for k in ("expert", "masked_random") if k in jobs]
    rows += [(k, f"BC (graph network), {d:,} demonstrations") for d, k in bcs]
    rows += [(k, labels[k]) for k in labels if k in jobs and k not in ("expert", "masked_random")]
    long_run = ((_load("bc_vs_rl_long") or {}).get("jobs") or {}).get("maskable_ppo_graph")
    budgets = res.get("args", {})
    short, long_ = budgets.get("search_budget_ms"), budgets.get("search_budget_long_ms")
    out += [f"**Imitation versus RL on one env** ({res['test_assemblies']} held-out feasible assemblies of 3-7 parts; "
            "greedy = the most probable action, MaskablePPO and BC among the valid ones, an invalid action ends the "
            "episode; oracle search = the agent's probabilities ordering a depth-first search pruned by the env's own "
            "validity table (privileged: the simulator is the model), with a time budget per episode that the "
            "measured mean plan time next to it may exceed; masked-random is the control without search):", "",
            md_table(["agent", "env steps", "training time", "greedy success", "dead end", "invalid action",
                      f"oracle search, {short:g} ms budget", "its mean plan time",
                      f"oracle search, {long_:g} ms budget", "source"],
                     [_agent_row(label, jobs[k], "bc_vs_rl") for k, label in rows] + (
                         [_agent_row(f"{labels['maskable_ppo_graph']}, longer run", long_run, "bc_vs_rl_long")]
                         if long_run else []))]
    out.append("")
    et = _load("episode_throughput")
    if et:
        p = et["pool"]
        out += [f"Episodes from a 20k-record dataset (stored validity tables, no MuJoCo at reset): "
                f"{p['warm']['steps_per_cpu_s']:,.0f} masked-random steps per CPU-second end to end "
                f"({p['cold']['steps_per_cpu_s']:,.0f} while every assembly is still new), "
                f"{et['resets_parsed_records']['per_cpu_s']:,.0f} resets per CPU-second on new assemblies, "
                f"{et['resets_fresh_records']['per_cpu_s']:,.0f} when each record's JSON is also decoded and "
                f"validated at that reset ({_src('episode_throughput')}).", ""]


def _agent_row(label: str, v: dict, source: str) -> list[str]:
    """One agent's row of the imitation-versus-RL table."""
    g = v["greedy"]
    return [label, f"{v['timesteps']:,}" if "timesteps" in v else "-",
            f"{v['train_seconds']:.0f} s" if "train_seconds" in v else "-", _f(g["success_rate"], 3, pct=True),
            _f(g["dead_end_rate"], 3, pct=True), _f(g["invalid_rate"], 3, pct=True),
            _f(v["search"]["success_rate"], 3, pct=True) if "search" in v else "-",
            f"{v['search']['plan_ms_mean']:.0f} ms" if "plan_ms_mean" in v.get("search", {}) else "-",
            _f(v["search_long"]["success_rate"], 3, pct=True) if "search_long" in v else "-", _src(source)]


# ------------------------------------------------------------------------------------------ benchmarks/README
def _glance_frames3d(out: list[str]) -> None:
    """The 3D level at a glance: why it exists (the pairwise gap), its physics check, difficulty and speed."""
    gap, settle, diff, speed = (_load(n) for n in ("pairwise_gap", "stability_settle", "frames3d_difficulty",
                                                  "frames3d_speed"))
    items = []
    if gap:
        sizes = sorted(gap["frames3d"], key=int)
        flat_max = max(gap["flat"].values())
        items.append(f"pairwise gap (share of reachable state-action pairs that facts observed on states of at most "
                     f"two parts compose wrongly): flat {_f(flat_max, 3, pct=True)} at every size (exact by "
                     f"construction); frames3d {_f(gap['frames3d'].get('7'), 3, pct=True)} at 7 parts, "
                     f"{_f(gap['frames3d'][sizes[0]], 3, pct=True)} at {sizes[0]} to "
                     f"{_f(gap['frames3d'][sizes[-1]], 3, pct=True)} at {sizes[-1]} ({_src('pairwise_gap')})")
    if settle:
        items.append(f"the analytic stability rule agrees with a MuJoCo settle test (free bodies under gravity, "
                     f"brackets welded) on {_f(settle['agreement'], 3, pct=True)} of {settle['states']:,} sampled "
                     f"states ({_f(settle['agreement_own_weight'], 3, pct=True)} without passing loads down; "
                     f"{_src('stability_settle')})")
    if diff:
        for lo, hi in ((3, 7), (8, 12)):
            rows = [diff["frames3d"][str(n)] for n in range(lo, hi + 1) if str(n) in diff["frames3d"]]
            if not rows:
                continue
            total = sum(r["assemblies"] for r in rows)
            kinds: dict[str, float] = {}
            for r in rows:
                for k, v in r["infeasible_by_kind"].items():
                    kinds[k] = kinds.get(k, 0.0) + v * r["assemblies"]
            inf = sum(r["infeasible_share"] * r["assemblies"] for r in rows) / total
            by = ", ".join(f"{k} {_f(v / total, 3, pct=True)}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
            rs = [r["masked_random_success"] for r in rows if r["masked_random_success"] is not None]
            items.append(f"{lo}-{hi} parts: {_f(inf, 3, pct=True)} of natural frames infeasible ({by}); masked-random "
                         f"success on feasible ones {_f(sum(rs) / len(rs), 3, pct=True) if rs else '-'} "
                         f"({_src('frames3d_difficulty')})")
    ex = _load("frames3d_expert")
    if ex:
        items.append(f"the exact expert equals brute force over all N! orders on {ex['assemblies'] - ex['mismatches']} of "
                     f"{ex['assemblies']} natural 3-7-part frames, and {ex['sequences'] - ex['env_replay_failures']:,} of "
                     f"its {ex['sequences']:,} orders replay through the env ({_src('frames3d_expert')})")
    if speed:
        t7 = speed["table"].get("7")
        items.append(f"speed on one core: a 7-part table {_f(t7['mean_ms'], 1) if t7 else '-'} ms, expert labelling "
                     f"{speed['labelling']['rate_per_s']:,.1f} assemblies/s on the 3-7 mix, "
                     f"{speed['env_steps_per_s']['gym.make']:,.0f} env steps/s on stored tables ({_src('frames3d_speed')})")
    if items:
        out += ["**The 3D level** (`AssemblySeq3D-v0`: gravity, a hold budget of 1, full robot motion; natural "
                "frames of 3-15 parts):", ""] + [f"* {s}" for s in items] + [""]


def benchmarks_section() -> str:
    out = []
    for name, heading in SECTIONS:
        md_path = RESULTS / f"{name}.md"
        res = _load(name)
        if res is None or not md_path.exists():
            continue
        body = md_path.read_text()
        body = re.sub(r"^<!--.*?-->\s*", "", body, flags=re.S)  # the do-not-edit header
        body = re.sub(r"^Command: `.*?`\s*", "", body)
        body = re.sub(r"^## [^\n]*\n", "", body.lstrip(), count=1)  # the section heading replaces the file's own
        body = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 1) + " ", body, flags=re.M)  # nest headings
        out += [f"### {heading}", "", f"Script `benchmarks/{_script(res, name)}`; "
                f"result files `benchmarks/results/{name}.json` / `.md`.", "", "```bash",
                res.get("command") or "", "```", "", body.strip(), ""]
        for png in sorted(RESULTS.glob(f"{name}_*.png")):
            if _figure_owner(png.name) == name:
                out += [f"![{png.stem}](results/{png.name})", ""]
    return "\n".join(out)


def _script(res: dict, name: str) -> str:
    """The file of the script that wrote result ``name``: the module its command runs
    (``.venv/bin/python -m benchmarks.feasibility_binary ...`` -> ``feasibility_binary.py``)."""
    words = (res.get("command") or "").split()
    if len(words) > 2 and words[1] == "-m" and words[2].startswith("benchmarks."):
        return words[2].split(".", 1)[1].replace(".", "/") + ".py"
    raise SystemExit(f"benchmarks/results/{name}.json: its command {res.get('command')!r} names no benchmarks "
                     "module; rerun the script that wrote it")


def _figure_owner(png: str) -> str:
    """The longest result name that the figure's name starts with (``sequence_prediction_thesis_x.png``
    belongs to ``sequence_prediction_thesis``, not to ``sequence_prediction``)."""
    names = [p.stem for p in RESULTS.glob("*.json")]
    return max((n for n in names if png.startswith(n + "_")), key=len, default="")


# ------------------------------------------------------------------------------------------ main
def _replace(text: str, section: str, where: Path) -> str:
    start = text.find(BEGIN)
    stop = text.find(END)
    if start < 0 or stop < start:
        raise SystemExit(f"{where}: no '{BEGIN}' ... '{END}' markers")
    return text[: start + len(BEGIN)] + "\n" + section.strip() + "\n" + text[stop:]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="exit 1 if a README differs from the result files")
    args = p.parse_args(argv)
    jobs: list[tuple[Path, Callable[[], str]]] = [(ROOT / "README.md", readme_section),
                                                  (ROOT / "benchmarks" / "README.md", benchmarks_section)]
    stale = []
    for path, make in jobs:
        text = path.read_text()
        new = _replace(text, make(), path)
        if new != text:
            stale.append(path)
            if not args.check:
                atomic_write(path, new.encode("utf-8"))
    if args.check and stale:
        print("out of date (run .venv/bin/python -m benchmarks.summarize): " + ", ".join(str(p) for p in stale))
        return 1
    print("up to date" if args.check else f"wrote {', '.join(str(p) for p in stale) or 'nothing (up to date)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
