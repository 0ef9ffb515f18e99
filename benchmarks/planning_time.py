"""Planning time per assembly size (3..15 parts) and replay success of the top-ranked plan.

A trained checkpoint (trained on 3-7 part assemblies) plans fresh feasible assemblies of every size
(``AssemblyGenerator(mode="feasible")``, seeded) with :meth:`agents.BCPolicy.plan` (threshold 0.5,
``max_sequences`` 1000, a wall-time budget) on ONE torch thread. Reported per size: median / p90 plan
time, the share of searches cut by the budget, states evaluated, sequences returned, and whether the
top-ranked sequence succeeds when replayed through ``AssemblySeq-v0``. Outputs ``runs/planning_time/``.

Run::

    .venv/bin/python benchmarks/planning_time.py --checkpoint runs/sequence_prediction/model.pt
    # or train a model first on a dataset:
    .venv/bin/python benchmarks/planning_time.py --dataset runs/data/default20k --epochs 8
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import _common as C  # benchmarks/ is sys.path[0] when a script here runs
import numpy as np


@dataclass
class Args:
    checkpoint: str | None = field(default=None, metadata={"help": "trained checkpoint (else train one)"})
    dataset: str = field(default="runs/data/default20k", metadata={"help": "dataset to train on without --checkpoint"})
    out: str = field(default="runs/planning_time", metadata={"help": "output directory"})
    sizes: tuple[int, ...] = field(default=tuple(range(3, 16)), metadata={"help": "assembly sizes"})
    per_size: int = field(default=20, metadata={"help": "assemblies per size"})
    time_budget: float | None = field(default=0.5, metadata={"help": "planning time budget [s]"})
    max_sequences: int | None = 1000
    threshold: float | None = field(default=None, metadata={"help": "planner threshold (default: the policy's, "
                                                                    "0.5 for the thesis's planner)"})
    head: str = field(default="", metadata={"help": "step probability expert | valid | min (default: the "
                                                     "checkpoint's; valid/min need a validity model)"})
    epochs: int = field(default=8, metadata={"help": "training epochs without --checkpoint"})
    max_assemblies: int | None = 4000
    variant: str = "improved"
    patience: int | None = 3
    replay: bool = True
    fallback_thresholds: str = field(default="0.25,0.05", metadata={"help": "comma list for the fallback row"})
    seed: int = 0
    threads: int | None = field(default=1, metadata={"help": "torch threads while planning (1 = one core)"})
    progress: bool = False


def run(args: Args) -> dict:
    import gymnasium as gym
    import torch

    import asp_gym  # noqa: F401
    from agents.evaluation import replay_sequence
    from agents.planner import BCPolicy
    from asp_gym.generator import AssemblyGenerator

    C.setup(args.seed, None)
    res: dict = {}
    if args.checkpoint:
        pol = BCPolicy.load(args.checkpoint, **({"head": args.head} if args.head else {}))
        res["checkpoint"] = args.checkpoint
    else:
        data = C.load_feasible(args.dataset, args.max_assemblies or None, args.seed)
        pol = C.train(data, args)
        ckpt = Path(args.out) / "model.pt"
        pol.save(ckpt)
        res["checkpoint"] = str(ckpt)
        res["train_seconds"] = pol.train_info["wall_seconds"]
    if args.threshold is None:
        args.threshold = pol.threshold
    res["head"], res["threshold"] = pol.head, args.threshold
    torch.set_num_threads(int(args.threads or 1))
    env = gym.make("AssemblySeq-v0", max_parts=max(args.sizes))
    pol.plan(AssemblyGenerator(3, 3).sample(np.random.default_rng(0)))  # warm-up
    rng = np.random.default_rng(args.seed)
    by_size = {}
    for n in args.sizes:
        gen = AssemblyGenerator(min_parts=n, max_parts=n, mode="feasible")
        times, cut, states, nseq, ok, ok_fb, ok_val, times_val = [], [], [], [], [], [], [], []
        fb = tuple(float(x) for x in args.fallback_thresholds.split(",") if x.strip())
        tg = time.perf_counter()
        asms = [gen.sample(rng) for _ in range(args.per_size)]
        t_gen = time.perf_counter() - tg
        for a in asms:
            t0 = time.perf_counter()
            plans = pol.plan(a, threshold=args.threshold, max_sequences=args.max_sequences,
                             time_budget=args.time_budget)
            times.append(1000 * (time.perf_counter() - t0))
            cut.append(plans.stopped_by == "time_budget")
            states.append(plans.states_evaluated)
            nseq.append(len(plans))
            if args.replay:
                good = bool(plans) and replay_sequence(env, a, plans[0].sequence)[0]
                ok.append(good)
                if not plans and fb:
                    alt = pol.plan(a, threshold=args.threshold, max_sequences=args.max_sequences,
                                   time_budget=args.time_budget, fallback_thresholds=fb)
                    good = bool(alt) and replay_sequence(env, a, alt[0].sequence)[0]
                ok_fb.append(good)
                table = env.unwrapped.validity_table(a)
                t1 = time.perf_counter()
                val = pol.plan(a, threshold=args.threshold, max_sequences=args.max_sequences,
                               time_budget=args.time_budget, validate=table, fallback_thresholds=fb)
                times_val.append(1000 * (time.perf_counter() - t1))
                ok_val.append(bool(val) and replay_sequence(env, a, val[0].sequence)[0])
        by_size[n] = {"plan_ms_median": float(np.median(times)), "plan_ms_p90": float(np.percentile(times, 90)),
                      "plan_ms_max": float(np.max(times)), "budget_cut_rate": float(np.mean(cut)),
                      "states_evaluated_mean": float(np.mean(states)), "sequences_mean": float(np.mean(nseq)),
                      "no_sequence_rate": float(np.mean([k == 0 for k in nseq])),
                      "replay_success": float(np.mean(ok)) if ok else None,
                      "replay_success_fallback": float(np.mean(ok_fb)) if ok_fb else None,
                      "replay_success_validated": float(np.mean(ok_val)) if ok_val else None,
                      "plan_ms_median_validated": float(np.median(times_val)) if times_val else None,
                      "generate_seconds": t_gen}
        print(f"{n} parts: median {by_size[n]['plan_ms_median']:.1f} ms, cut {by_size[n]['budget_cut_rate']:.2f}, "
              f"replay {by_size[n]['replay_success']}", flush=True)
    env.close()
    res["by_size"] = by_size
    res["config"] = pol.config.to_dict()
    return res


def report(args: Args, res: dict) -> tuple[str, dict]:
    rows = [[n, d["plan_ms_median"], d["plan_ms_p90"], d["budget_cut_rate"], d["states_evaluated_mean"],
             d["sequences_mean"], d["no_sequence_rate"], d["replay_success"], d["replay_success_fallback"],
             d["replay_success_validated"], d["plan_ms_median_validated"]] for n, d in res["by_size"].items()]
    md = (f"## Planning time ({args.per_size} feasible assemblies per size, {args.threads} thread, time budget "
          f"{args.time_budget} s, max_sequences {args.max_sequences}, threshold {args.threshold})\n\n"
          f"Checkpoint `{res['checkpoint']}` ({res['config']['variant']}), trained on 3-7 part assemblies; "
          f"step probability head `{res.get('head', 'expert')}`.\n\n"
          + C.md_table(["parts", "median ms", "p90 ms", "cut by budget", "states evaluated", "sequences",
                        "no sequence", f"top-1 replay (head {res.get('head', 'expert')})", "+ fallback thresholds",
                        "+ validity pruning", "validated median ms"], rows)
          + f"\n\nPlanner: model-only Algorithm 1 at threshold {args.threshold} (head `expert` is the thesis's "
            f"network alone; `min` adds the learned validity model). Fallback: retry with "
            f"thresholds {args.fallback_thresholds} when nothing was found. Validity pruning: the planner also "
            "drops actions the env's validity table rejects (plus the fallback).\n")
    plt = C.plt()
    fig, ax = plt.subplots(figsize=(5, 3))
    ns = list(res["by_size"])
    ax.semilogy(ns, [res["by_size"][n]["plan_ms_median"] for n in ns], "o-", label="median")
    ax.semilogy(ns, [res["by_size"][n]["plan_ms_p90"] for n in ns], "s--", label="p90")
    if args.time_budget:
        ax.axhline(1000 * args.time_budget, color="gray", lw=0.8, label="budget")
    ax.set_xlabel("assembly size (parts)")
    ax.set_ylabel("plan time [ms]")
    ax.legend()
    fig.tight_layout()
    return md, {"plan_time.png": fig}


def main(argv=None) -> int:
    args = C.parse_args(Args, argv, __doc__.split("\n")[0])
    res = run(args)
    md, figs = report(args, res)
    C.write_outputs(args.out, args, res, md, figs, C.command_line("benchmarks/planning_time.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
