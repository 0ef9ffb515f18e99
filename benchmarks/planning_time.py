"""Planning time per assembly size (3..15 parts) and replay success of the top-ranked plan, per head.

A trained policy (trained on 3-7 part assemblies) plans fresh feasible assemblies of every size
(``AssemblyGenerator(mode="feasible")``, seeded; the same assemblies for every head) with
:meth:`agents.BCPolicy.plan` on ONE torch thread, once per step-probability head (``--heads``; default:
every head the policy has). Reported per size and head: median / p90 plan time, the share of searches
cut by the time budget, states evaluated, and whether the top-ranked sequence succeeds when replayed
through ``AssemblySeq-v0``. For the network head also: with fallback thresholds, and with the env's
validity table pruning the search (not model-only). Writes ``benchmarks/results/planning_time.*``.

Run (the committed result; trains the default policy first when no checkpoint is given)::

    .venv/bin/python -m benchmarks.planning_time --checkpoint runs/sp_relational/models/fold0_validity.pt
    .venv/bin/python -m benchmarks.planning_time --dataset runs/data/default20k --epochs 8   # or train one
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/planning_time.py: run it from the repository root as "
                     "`python -m benchmarks.planning_time`") from None


@dataclass
class Args:
    checkpoint: str | None = field(default=None, metadata={"help": "trained policy checkpoint (else train the "
                                                                    "default policy on --dataset)"})
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset to train on without --checkpoint"})
    out: str = field(default="runs/planning_time", metadata={"help": "directory of the trained model"})
    results_dir: str = field(default="", metadata={"help": "where the result files go (default benchmarks/results)"})
    name: str = field(default="", metadata={"help": "suffix of the result file name (planning_time_<name>)"})
    heads: str = field(default="", metadata={"help": "comma list of heads to time (default: all the policy has)"})
    sizes: tuple[int, ...] = field(default=tuple(range(3, 16)), metadata={"help": "assembly sizes"})
    per_size: int = field(default=20, metadata={"help": "assemblies per size"})
    time_budget: float | None = field(default=0.5, metadata={"help": "planning time budget [s]"})
    max_sequences: int | None = field(default=1000, metadata={"help": "cap on returned sequences"})
    fallback_thresholds: str = field(default="0.25,0.05", metadata={"help": "comma list for the network head's "
                                                                            "fallback rows"})
    epochs: int = field(default=8, metadata={"help": "training epochs without --checkpoint"})
    max_assemblies: int | None = field(default=4000, metadata={"help": "training records without --checkpoint"})
    variant: str = field(default="relational", metadata={"help": "network variant without --checkpoint"})
    patience: int | None = 3
    validity_min_steps: int | None = field(default=None, metadata={"help": "smoke tests only: fewer optimiser "
                                                                           "steps of the validity model trained "
                                                                           "without --checkpoint (default: the "
                                                                           "library default)"})
    seed: int = 0
    threads: int | None = field(default=1, metadata={"help": "torch threads while planning (1 = one core)"})
    progress: bool = False


def _time_head(pol, head: str, asms, env, args: Args, fallback: tuple[float, ...]) -> dict:
    from agents.evaluation import replay_sequence

    hp = pol.with_search(head=head, max_sequences=args.max_sequences, time_budget_s=args.time_budget)
    hp.plan(asms[0])  # warm-up
    times, cut, states, nseq, ok, ok_fb, ok_val, times_val = [], [], [], [], [], [], [], []
    for a in asms:
        t0 = time.perf_counter()
        plans = hp.plan(a)
        times.append(1000 * (time.perf_counter() - t0))
        cut.append(plans.stopped_by == "time_budget")
        states.append(plans.states_evaluated)
        nseq.append(len(plans))
        good = bool(plans) and replay_sequence(env, a, plans[0].sequence)[0]
        ok.append(good)
        if head == "network":
            if not plans and fallback:
                alt = hp.plan(a, fallback_thresholds=fallback)
                good = bool(alt) and replay_sequence(env, a, alt[0].sequence)[0]
            ok_fb.append(good)
            table = env.unwrapped.validity_table(a)
            t1 = time.perf_counter()
            val = hp.plan(a, validate=table, fallback_thresholds=fallback)
            times_val.append(1000 * (time.perf_counter() - t1))
            ok_val.append(bool(val) and replay_sequence(env, a, val[0].sequence)[0])
    row = {"threshold": hp.threshold, "plan_ms_median": float(np.median(times)),
           "plan_ms_p90": float(np.percentile(times, 90)), "budget_cut_rate": float(np.mean(cut)),
           "states_evaluated_mean": float(np.mean(states)), "sequences_mean": float(np.mean(nseq)),
           "replay_success": float(np.mean(ok))}
    if head == "network":
        row.update({"replay_success_fallback": float(np.mean(ok_fb)),
                    "replay_success_validated": float(np.mean(ok_val)),
                    "plan_ms_median_validated": float(np.median(times_val))})
    return row


def run(args: Args) -> dict:
    import gymnasium as gym
    import torch

    import asp_gym  # noqa: F401
    from agents import BCPolicy
    from agents.step_scores import HEAD_REGISTRY, HEADS
    from asp_gym.generator import AssemblyGenerator

    res: dict = {}
    if args.checkpoint:
        pol = BCPolicy.load(args.checkpoint)
        res["checkpoint"] = args.checkpoint
    else:
        C.setup(None)
        data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed)
        from agents import ValidityModelConfig

        vc = True if args.validity_min_steps is None else ValidityModelConfig(min_steps=args.validity_min_steps)
        pol = C.train(data, args, validity=vc)
        ckpt = Path(args.out) / "model.pt"
        pol.save(ckpt)
        res["checkpoint"] = str(ckpt)
        res["train_seconds"] = pol.train_info["wall_seconds"]
    heads = [h.strip() for h in args.heads.split(",") if h.strip()] or [
        h for h, spec in HEAD_REGISTRY.items() if not spec.needs_validity or pol.validity is not None]
    for h in heads:
        if h not in HEADS:
            raise SystemExit(f"--heads: unknown head {h!r}; choose from {HEADS}")
    res.update({"variant": pol.config.variant, "parameters": pol.model.num_parameters(), "robot": pol.robot.name,
                "heads": heads, "has_validity_model": pol.validity is not None})
    torch.set_num_threads(int(args.threads or 1))
    env = gym.make("AssemblySeq-v0", max_parts=max(args.sizes), robot=pol.robot)
    fallback = tuple(float(x) for x in args.fallback_thresholds.split(",") if x.strip())
    rng = np.random.default_rng(args.seed)
    by_size: dict[int, dict] = {}
    for n in args.sizes:
        gen = AssemblyGenerator(min_parts=n, max_parts=n, mode="feasible", robot=pol.robot)
        asms = [gen.sample(rng) for _ in range(args.per_size)]
        by_size[n] = {h: _time_head(pol, h, asms, env, args, fallback) for h in heads}
        print(f"{n} parts: " + "; ".join(f"{h} median {d['plan_ms_median']:.1f} ms, replay {d['replay_success']:.2f}"
                                         for h, d in by_size[n].items()), flush=True)
    env.close()
    res["by_size"] = by_size
    res["network_config"] = pol.config.to_dict()
    return res


def report(args: Args, res: dict) -> tuple[str, dict]:
    heads = res["heads"]
    names = {"network": f"{res['variant']} network alone (head `network`)",
             "validity": "learned validity model alone (head `validity`)",
             "network_min_validity": f"{res['variant']} network capped by the validity model "
                                     "(head `network_min_validity`)"}
    sizes = list(res["by_size"])
    md = (f"## Planning time per assembly size\n\n{args.per_size} fresh feasible assemblies per size (seed "
          f"{args.seed}), one torch thread, time budget {args.time_budget} s, at most {args.max_sequences} "
          f"sequences. Policy `{res['checkpoint']}`: {res['variant']} network ({res['parameters']:,} parameters)"
          f"{' + learned validity model' if res['has_validity_model'] else ''}, robot `{res['robot']}`, trained "
          f"on 3-7 part assemblies. Model-only planning (thesis Algorithm 1) unless a row says otherwise; every "
          f"top-ranked plan is replayed through AssemblySeq-v0.\n\n")
    head_row = ["", *[str(n) for n in sizes]]
    rows = []
    for h in heads:
        d = {n: res["by_size"][n][h] for n in sizes}
        rows.append([f"median plan time [ms], {names[h]}", *[d[n]["plan_ms_median"] for n in sizes]])
        rows.append([f"searches cut by the budget, {names[h]}", *[d[n]["budget_cut_rate"] for n in sizes]])
        rows.append([f"top-1 replay success, {names[h]}", *[d[n]["replay_success"] for n in sizes]])
        if h == "network":
            rows.append([f"top-1 replay, network + fallback thresholds {args.fallback_thresholds}",
                         *[d[n]["replay_success_fallback"] for n in sizes]])
            rows.append(["top-1 replay, network + the env's validity table pruning (not model-only)",
                         *[d[n]["replay_success_validated"] for n in sizes]])
    md += C.md_table(["parts", *head_row[1:]], rows) + "\n"
    if "validity" in heads and all(res["by_size"][n]["validity"]["replay_success"] == 1.0 for n in sizes):
        md += ("\nThe learned validity model replays every plan: validity in this simulator is pairwise and "
               "state-independent by construction (a fixed descent per grasp variant), and the model, given the "
               "grasp set, composes the learned per-grasp reachability and per-pair collision facts exactly; "
               "those facts do not depend on the assembly size.\n")
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    for h in heads:
        ax.semilogy(sizes, [res["by_size"][n][h]["plan_ms_median"] for n in sizes], "o-", label=f"head {h}")
    if args.time_budget:
        ax.axhline(1000 * args.time_budget, color="gray", lw=0.8, label="budget")
    ax.set_xlabel("assembly size (parts)")
    ax.set_ylabel("median plan time [ms]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return md, {"plan_time.png": fig}


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    md, figs = report(args, res)
    name = "planning_time" + (f"_{args.name}" if args.name else "")
    C.write_outputs(name, args, res, md, figs, C.command_line("benchmarks.planning_time", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
