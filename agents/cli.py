"""The ``asp-gym`` command: subcommands of every layer in one parser.

``asp_gym.cli.register`` adds the environment's subcommands (``sample``, ``check``, ``render``,
``env-demo``), ``experts.cli.register`` the dataset ones (``generate``, ``dataset-stats``), and this module
``train``, ``plan``, ``evaluate`` and ``demo``::

    asp-gym generate runs/data/default20k --num 20000
    asp-gym train runs/data/default20k --out runs/bc/model.pt --epochs 33 --variant improved
    asp-gym plan runs/bc/model.pt assembly.json --top 5
    asp-gym evaluate runs/bc/model.pt --dataset runs/data/default20k --max-assemblies 500
    asp-gym demo                      # generate a small dataset, train, plan, print metrics, save a PNG
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main", "build_parser", "run_demo", "DemoConfig"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="asp-gym", description="Learned robotic assembly sequence planning.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    missing = []
    for mod in ("asp_gym.cli", "experts.cli"):
        try:
            register = importlib.import_module(mod).register
        except (ImportError, AttributeError) as exc:
            missing.append(f"{mod} ({exc})")
            continue
        register(sub)
    parser.set_defaults(_missing_layers=missing)
    _register_agents(sub)
    return parser


def _register_agents(sub) -> None:
    t = sub.add_parser("train", help="behaviour-clone the expert (Graph Assembly Network)",
                       description="Train a Graph Assembly Network on an expert dataset and save a checkpoint.")
    t.add_argument("dataset", help="dataset directory (asp-gym generate)")
    t.add_argument("--out", default="runs/bc/model.pt", help="checkpoint path (default runs/bc/model.pt)")
    t.add_argument("--epochs", type=int, default=33, help="maximum epochs (default 33, thesis)")
    t.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    t.add_argument("--variant", choices=("original", "improved"), default="original",
                   help="network variant (default original = thesis)")
    t.add_argument("--state-blocks", type=int, default=None, help="state-aware surface blocks (improved)")
    t.add_argument("--hidden-channels", type=int, default=94, help="block width (default 94)")
    t.add_argument("--batch-size", type=int, default=256, help="states per batch (default 256)")
    t.add_argument("--lr", type=float, default=0.002182, help="Adam learning rate (default 0.002182)")
    t.add_argument("--val-fraction", type=float, default=0.1, help="held-out assemblies (default 0.1)")
    t.add_argument("--patience", type=int, default=5, help="early-stopping patience in epochs (default 5)")
    t.add_argument("--binary", action="store_true", help="add infeasible assemblies with all-zero targets")
    t.add_argument("--max-assemblies", type=int, default=None, help="use at most this many records")
    t.add_argument("--validity", action="store_true",
                   help="also fit the learned validity model (not in the thesis; plans with it, head 'valid')")
    t.add_argument("--threads", type=int, default=None, help="torch threads")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=cmd_train)

    p = sub.add_parser("plan", help="plan assembly sequences with a trained checkpoint (Algorithm 1)")
    p.add_argument("checkpoint", help="checkpoint file (asp-gym train)")
    p.add_argument("assembly", help="assembly JSON file")
    p.add_argument("--threshold", type=float, default=None,
                   help="probability threshold (default: the checkpoint's, 0.5 for the thesis's planner)")
    p.add_argument("--head", choices=("expert", "valid", "min"), default=None,
                   help="step probability (default: the checkpoint's; valid/min need a validity model)")
    p.add_argument("--max-sequences", type=int, default=1000, help="cap on returned sequences (default 1000)")
    p.add_argument("--time-budget", type=float, default=None, help="planning time budget [s]")
    p.add_argument("--score", choices=("min", "product"), default="min", help="sequence score (default min)")
    p.add_argument("--top", type=int, default=5, help="sequences to print (default 5)")
    p.add_argument("--replay", action="store_true", help="replay the top sequence in AssemblySeq-v0")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_plan)

    e = sub.add_parser("evaluate", help="evaluate a checkpoint: policy episodes and/or expert metrics")
    e.add_argument("checkpoint", help="checkpoint file")
    e.add_argument("--dataset", default=None, help="labelled dataset: compute the thesis metrics on its records")
    e.add_argument("--max-assemblies", type=int, default=500, help="records to evaluate (default 500)")
    e.add_argument("--episodes", type=int, default=100, help="env episodes without --dataset (default 100)")
    e.add_argument("--mode", choices=("greedy", "plan"), default="plan", help="policy mode for episodes")
    e.add_argument("--min-parts", type=int, default=3)
    e.add_argument("--max-parts", type=int, default=7)
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=cmd_evaluate)

    d = sub.add_parser("demo", help="the main job: small dataset -> train -> plan -> metrics -> PNG",
                       description="Generate a small expert dataset, train the network for a few epochs, plan "
                                   "held-out assemblies, print the metrics (incl. replay success through the env) "
                                   "and save a rendered strip of one planned sequence.")
    d.add_argument("--out", default="runs/demo", help="output directory (default runs/demo)")
    d.add_argument("--num", type=int, default=DemoConfig.num_assemblies, help="assemblies to generate")
    d.add_argument("--epochs", type=int, default=DemoConfig.epochs, help="training epochs")
    d.add_argument("--variant", choices=("original", "improved"), default=DemoConfig.variant)
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--workers", type=int, default=1, help="dataset worker processes (default 1)")
    d.set_defaults(func=cmd_demo)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        for m in args._missing_layers:
            print(f"note: subcommands of {m} are unavailable", file=sys.stderr)
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, ValueError) as exc:
        print(f"asp-gym {args.command}: error: {exc}", file=sys.stderr)
        return 1


# --------------------------------------------------------------------------------------- commands
def cmd_train(args) -> int:
    import experts
    from agents.train import train_bc

    data = experts.load_dataset(args.dataset)
    if args.max_assemblies is not None:
        data = data[: args.max_assemblies]
    t0 = time.perf_counter()
    pol = train_bc(
        data, epochs=args.epochs, seed=args.seed, variant=args.variant, state_blocks=args.state_blocks,
        hidden_channels=args.hidden_channels, batch_size=args.batch_size, lr=args.lr,
        val_fraction=args.val_fraction, patience=args.patience, binary=args.binary,
        num_threads=args.threads, progress=not args.no_progress, validity=args.validity)
    pol.save(args.out, meta={"dataset": str(args.dataset)})
    info = pol.train_info
    print(f"trained {pol.config.variant} ({pol.model.num_parameters()} parameters) on "
          f"{info['num_train_samples']} states of {info['num_train_assemblies']} assemblies: "
          f"{len(info['history'])} epochs ({info['stopped']}), best val loss {info['best_val_loss']}, "
          f"{time.perf_counter() - t0:.1f} s")
    if pol.validity is not None:
        vi = info["validity_model"]
        print(f"fitted the validity model on {vi['num_pair_samples']} part pairs in {vi['train_seconds']:.1f} s "
              f"(plans with head {pol.head!r}, threshold {pol.threshold})")
    print(f"wrote {args.out}")
    return 0


def cmd_plan(args) -> int:
    from agents.planner import BCPolicy
    from asp_gym.assembly import Assembly

    pol = BCPolicy.load(args.checkpoint, **({"head": args.head} if args.head else {}))
    a = Assembly.from_json(Path(args.assembly).read_text())
    res = pol.plan(a, threshold=args.threshold, max_sequences=args.max_sequences, time_budget=args.time_budget,
                   score=args.score)
    out = {"num_parts": a.num_parts, "num_sequences": len(res), "elapsed_ms": 1000 * res.elapsed_s,
           "exhaustive": res.exhaustive, "sequences": [
               {"sequence": list(p.sequence), "score": p.score} for p in res[: args.top]]}
    if args.replay and res:
        import gymnasium as gym

        import asp_gym  # noqa: F401
        from agents.evaluation import replay_sequence

        env = gym.make("AssemblySeq-v0", max_parts=max(7, a.num_parts))
        ok, why = replay_sequence(env, a, res[0].sequence)
        out["replay"] = {"success": ok, "failure": why}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{len(res)} sequences for a {a.num_parts}-part assembly in {out['elapsed_ms']:.1f} ms"
              f"{'' if res.exhaustive else ' (search cut: ' + str(res.stopped_by) + ')'}")
        for p in res[: args.top]:
            print(f"  score {p.score:.4f}  {list(p.sequence)}")
        if "replay" in out:
            print(f"replay of the top sequence: {'success' if out['replay']['success'] else out['replay']['failure']}")
    return 0


def cmd_evaluate(args) -> int:
    from agents.planner import BCPolicy

    if args.dataset:
        import experts
        from agents.evaluation import evaluate_records

        pol = BCPolicy.load(args.checkpoint)
        data = experts.load_dataset(args.dataset).feasible_only()[: args.max_assemblies]
        rep = evaluate_records(pol, data, replay="env", progress=True)
        print(_report_table(rep))
        return 0
    import gymnasium as gym

    import asp_gym  # noqa: F401
    from agents.policies import evaluate

    pol = BCPolicy.load(args.checkpoint, mode=args.mode)
    feats = pol.config.features
    env = gym.make("AssemblySeq-v0", min_parts=args.min_parts, max_parts=args.max_parts,
                   workspace_features=bool(feats.workspace or feats.contact))
    res = evaluate(pol, env, episodes=args.episodes, seed=args.seed)
    print(res.summary())
    return 0


def _report_table(rep) -> str:
    rows = ["| parts | assemblies | step AUC | seq AUC | P@1 | P@5 | P@10 | top-1 replay | plan ms (median) |",
            "|---|---|---|---|---|---|---|---|---|"]

    def f(x):
        return "-" if x is None or x != x else f"{x:.3f}"

    for n, d in sorted(rep.by_size.items()):
        pk = d["p_at_k"]
        rows.append(f"| {n} | {d['num_assemblies']} | {f(d['step_auc'])} | {f(d['seq_auc'])} | {f(pk.get(1))} | "
                    f"{f(pk.get(5))} | {f(pk.get(10))} | {f(d['replay_success'])} | {d['plan_ms_median']:.1f} |")
    rows.append(f"\nmacro step AUC {f(rep.step_auc_macro)}, macro sequence AUC {f(rep.seq_auc_macro)}, "
                f"top-1 replay success {f(rep.replay_success)}")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------- demo
class DemoConfig:
    """Built-in budget of ``asp-gym demo`` (a few minutes on 2 cores)."""

    num_assemblies = 1500
    epochs = 10
    variant = "improved"
    test_fraction = 0.1


def run_demo(out: str | Path = "runs/demo", num_assemblies: int = DemoConfig.num_assemblies,
             epochs: int = DemoConfig.epochs, variant: str = DemoConfig.variant, seed: int = 0, workers: int = 1,
             stream=sys.stdout, validity_min_steps: int = 4000) -> dict:
    """Generate a small dataset (reused when present), train, plan held-out assemblies, print metrics,
    replay the top plans through the env and save a PNG strip of one planned sequence."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym

    import asp_gym  # noqa: F401
    import experts
    from agents.evaluation import evaluate_records
    from agents.planner import BCPolicy
    from agents.train import train_bc
    from agents.validity_model import fit_validity_model

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data_dir = out / f"data_{num_assemblies}_s{seed}"
    t0 = time.perf_counter()
    if (data_dir / "manifest.json").exists():
        res = experts.generate_dataset(data_dir, num_assemblies, seed=seed, workers=workers, resume=True,
                                       progress=False)
    else:
        res = experts.generate_dataset(data_dir, num_assemblies, seed=seed, workers=workers, progress=False)
    data = experts.load_dataset(data_dir)
    t_gen = time.perf_counter() - t0
    print(f"[demo] dataset: {len(data)} assemblies ({res.num_feasible} feasible) in {data_dir} "
          f"({t_gen:.0f} s)", file=stream)
    train, test = data.split((1 - DemoConfig.test_fraction, DemoConfig.test_fraction), seed=seed)
    t1 = time.perf_counter()
    pol = train_bc(train.feasible_only(), epochs=epochs, seed=seed, variant=variant, progress=False, patience=None)
    t_train = time.perf_counter() - t1
    ckpt = pol.save(out / "model.pt")
    info = pol.train_info
    print(f"[demo] trained {variant} network ({pol.model.num_parameters()} parameters) for {len(info['history'])} "
          f"epochs on {info['num_train_samples']} states in {t_train:.0f} s -> {ckpt}", file=stream)
    env = gym.make("AssemblySeq-v0", max_parts=7, render_mode="rgb_array")
    rep = evaluate_records(pol, test.feasible_only(), replay="env", env=env)
    print("[demo] held-out feasible assemblies (threshold 0.5, all sequences):", file=stream)
    print(_report_table(rep), file=stream)
    vrep = evaluate_records(pol, test.feasible_only(), replay="env", env=env, validate=True, step_metrics=False)
    print(f"[demo] with validity pruning (the planner also drops actions the env's ValidityTable rejects): "
          f"top-1 replay success {vrep.replay_success:.3f}", file=stream)
    t2 = time.perf_counter()
    vm = fit_validity_model(train, seed=seed, min_steps=validity_min_steps)
    lpol = BCPolicy(pol.model, validity=vm)
    lckpt = lpol.save(out / "model_validity.pt")
    lrep = evaluate_records(lpol, test.feasible_only(), threshold=lpol.threshold, replay="env", env=env,
                            step_metrics=False)
    print(f"[demo] fitted the learned validity model (reachability + pairwise collisions from the part poses) "
          f"in {time.perf_counter() - t2:.0f} s -> {lckpt}; planning with it (model-only, head "
          f"{lpol.head!r}, threshold {lpol.threshold}):", file=stream)
    print(_report_table(lrep), file=stream)
    png = _render_strip(lpol, test.feasible_only(), env, out / "planned_sequence.png")
    if png:
        print(f"[demo] rendered the top planned sequence of a held-out assembly -> {png}", file=stream)
    env.close()
    summary = {"dataset": str(data_dir), "checkpoint": str(ckpt), "generate_seconds": t_gen,
               "train_seconds": t_train, "report": rep.to_dict(), "validated_report": vrep.to_dict(),
               "learned_validity_report": lrep.to_dict(), "png": str(png) if png else None,
               "total_seconds": time.perf_counter() - t0}
    (out / "demo.json").write_text(json.dumps(summary, indent=2))
    print(f"[demo] done in {summary['total_seconds']:.0f} s; summary in {out / 'demo.json'}", file=stream)
    return summary


def _render_strip(pol, records, env, path: Path) -> Path | None:
    """Frames after each step of the top planned sequence of the largest record, side by side."""
    import numpy as np

    from asp_gym.sim.render import save_png

    recs = sorted(records, key=lambda r: -r.num_parts)
    for rec in recs[:10]:
        plans = pol.plan(rec.assembly, max_sequences=1)
        if not plans:
            continue
        env.reset(options={"assembly": rec.assembly})
        frames = [env.render()]
        ok = False
        for a in plans[0].sequence:
            _, _, term, _, info = env.step(a)
            frames.append(env.render())
            if term:
                ok = bool(info.get("is_success"))
                break
        if not ok:
            continue
        small = [f[::2, ::2] for f in frames]
        rows = [np.concatenate(small[i: i + 4] + [np.zeros_like(small[0])] * max(0, i + 4 - len(small)), axis=1)
                for i in range(0, len(small), 4)]
        save_png(path, np.concatenate(rows, axis=0))
        return path
    return None


def cmd_demo(args) -> int:
    run_demo(args.out, args.num, args.epochs, args.variant, args.seed, args.workers)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
