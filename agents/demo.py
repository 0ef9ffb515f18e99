"""The main job with built-in defaults (``asp-gym demo``, ``make demo``).

Generate a small expert dataset (reused when present), train the default planner with
:func:`agents.train_bc` and no options, plan the held-out feasible assemblies, report the thesis's metrics
with every plan replayed through ``AssemblySeq-v0``, run the policy in the env with :func:`agents.evaluate`,
and write an animated GIF of one planned sequence (the arm descending for each part).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TextIO

from asp_gym.checks import check_int

__all__ = ["DemoConfig", "run_demo", "report_table"]


@dataclass(frozen=True)
class DemoConfig:
    """Budget of the demo (about 3 minutes on one core with the defaults).

    :param out: output directory (dataset, checkpoint, GIF, ``demo.json``).
    :param num_assemblies: assemblies to generate (3-7 parts, the default mix).
    :param epochs: network training epochs (early stopping off).
    :param test_fraction: share of assemblies held out for evaluation.
    :param seed: seed of generation, split and training.
    :param workers: dataset worker processes.
    :param threads: torch intra-op threads for the whole run (training, planning, episodes), restored
        afterwards (None: leave torch's setting). One thread: 5-10x faster on a shared 2-core machine,
        about 1.3x slower on an idle one (benchmarks/results/profile_training.md).
    :param gif: write an animated GIF of the top plan of the largest held-out assembly.
    :param progress: show a progress bar on stderr through every long phase.
    """

    out: str = "runs/demo"
    num_assemblies: int = 1500
    epochs: int = 10
    test_fraction: float = 0.1
    seed: int = 0
    workers: int = 1
    threads: int | None = 1
    gif: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        if self.num_assemblies < 10:
            raise ValueError(f"DemoConfig: num_assemblies={self.num_assemblies} must be >= 10")
        if self.epochs < 1 or self.workers < 1:
            raise ValueError("DemoConfig: epochs and workers must be >= 1")
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError(f"DemoConfig: test_fraction={self.test_fraction} must be in (0, 1)")
        check_int("DemoConfig.threads", self.threads, lo=1, optional=True)


def report_table(rep) -> str:
    """A Markdown table of a :class:`~agents.evaluation.PlanningReport`, per assembly size."""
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


def run_demo(config: DemoConfig | None = None, *, train=None, validity=True, stream: TextIO = sys.stdout) -> dict:
    """Run the demo and return its summary (also written to ``<out>/demo.json``).

    The output directory and, when a GIF is asked for, offscreen rendering (``MUJOCO_GL=egl``, which the
    ``asp-gym`` command and ``make demo`` do not set for you before Python starts) are checked before any
    work. With ``config.progress`` every long phase (generation, training, planning, the episodes, the
    GIF) shows a tqdm progress bar on stderr.

    :param config: the budget (:class:`DemoConfig`).
    :param train: optional :class:`~agents.train.TrainConfig` (tests pass a tiny budget; its ``epochs``,
        ``seed``, ``progress`` and ``num_threads`` are replaced by the config's).
    :param validity: passed to :func:`agents.train_bc` (tests pass a small ``ValidityModelConfig``).
    :param stream: where the report lines go.
    :raises RenderingUnavailableError: when ``config.gif`` and MuJoCo has no offscreen OpenGL backend.
    """
    cfg = config or DemoConfig()
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory; pass another --out")
    if cfg.gif:
        from asp_gym.sim.render import require_offscreen_gl

        require_offscreen_gl()  # before generating and training, not after
    out.mkdir(parents=True, exist_ok=True)
    from agents.runtime import torch_threads

    with torch_threads(cfg.threads):
        return _run(cfg, out, train, validity, stream)


def _run(cfg: DemoConfig, out: Path, train, validity, stream: TextIO) -> dict:
    t0 = time.perf_counter()
    data_dir, data, t_gen = _dataset(cfg, out, stream)
    train_set, test = data.split((1 - cfg.test_fraction, cfg.test_fraction), seed=cfg.seed)
    test_feasible = test.feasible_only()
    pol, ckpt, t_train = _train(cfg, train_set.feasible_only(), train, validity, out, stream)
    summary = {"config": asdict(cfg), "dataset": str(data_dir), "checkpoint": str(ckpt),
               "generate_seconds": t_gen, "train_seconds": t_train, "variant": pol.config.variant,
               "head": pol.head, **_evaluate(cfg, pol, test_feasible, out, stream),
               "total_seconds": time.perf_counter() - t0}
    (out / "demo.json").write_text(json.dumps(summary, indent=2, default=str))
    print(f"[demo] done in {summary['total_seconds']:.0f} s; summary in {out / 'demo.json'}", file=stream)
    return summary


def _dataset(cfg: DemoConfig, out: Path, stream: TextIO):
    """Generate the dataset (or reuse it); returns (its directory, the loaded dataset, seconds)."""
    import experts

    data_dir = out / f"data_{cfg.num_assemblies}_s{cfg.seed}"
    t0 = time.perf_counter()
    resume = (data_dir / "manifest.json").exists()
    res = experts.generate_dataset(data_dir, cfg.num_assemblies, seed=cfg.seed, workers=cfg.workers,
                                   resume=resume, progress=cfg.progress)
    data = experts.load_dataset(data_dir)
    t_gen = time.perf_counter() - t0
    print(f"[demo] dataset: {len(data)} assemblies of 3-7 parts ({res.num_feasible} feasible) in {data_dir} "
          f"({'reused' if resume else 'generated'}, {t_gen:.0f} s)", file=stream)
    return data_dir, data, t_gen


def _train(cfg: DemoConfig, records, train, validity, out: Path, stream: TextIO):
    """Train the default planner and save it; returns (the policy, the checkpoint, seconds)."""
    from agents.train import TrainConfig, train_bc

    tc = TrainConfig(epochs=cfg.epochs, seed=cfg.seed, patience=None, progress=cfg.progress, num_threads=cfg.threads)
    if train is not None:
        tc = type(train)(**{**asdict(train), "epochs": cfg.epochs, "seed": cfg.seed, "progress": cfg.progress,
                            "num_threads": cfg.threads})
    t1 = time.perf_counter()
    pol = train_bc(records, train=tc, validity=validity)
    t_train = time.perf_counter() - t1
    ckpt = pol.save(out / "model.pt")
    info = pol.train_info
    vi = info.get("validity_model", {})
    print(f"[demo] train_bc defaults: {pol.config.variant} network ({pol.model.num_parameters():,} parameters, "
          f"{len(info['history'])} epochs on {info['num_train_samples']} states) + learned validity model "
          f"({vi.get('num_pair_samples', 0):,} part pairs) in {t_train:.0f} s -> {ckpt}", file=stream)
    return pol, ckpt, t_train


def _evaluate(cfg: DemoConfig, pol, test_feasible, out: Path, stream: TextIO) -> dict:
    """Plan the held-out assemblies (the policy, then the network alone), run the policy in the env and
    write the GIF; returns the summary's reports."""
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
    from agents.evaluation import evaluate, evaluate_records

    env = gym.make("AssemblySeq-v0", max_parts=7)
    rep = evaluate_records(pol, test_feasible, replay="env", env=env, progress=cfg.progress)
    print(f"[demo] planning {len(test_feasible)} held-out feasible assemblies with the default head "
          f"{pol.head!r} (threshold {pol.threshold}, all sequences, top plan replayed in the env):", file=stream)
    print(report_table(rep), file=stream)
    net = pol.with_search(head="network")
    nrep = evaluate_records(net, test_feasible, replay="env", env=env, step_metrics=False, progress=cfg.progress)
    print(f"[demo] the network alone (head 'network', threshold {net.threshold}): macro sequence AUC "
          f"{nrep.seq_auc_macro:.3f}, top-1 replay success {nrep.replay_success:.3f}", file=stream)
    episodes = evaluate(pol, env, assemblies=[r.assembly for r in test_feasible], seed=cfg.seed,
                        progress=cfg.progress)
    print(f"[demo] agents.evaluate (the policy acting step by step in AssemblySeq-v0): {episodes.summary()}",
          file=stream)
    env.close()
    gif = None
    if cfg.gif:
        gif = _write_gif(pol, test_feasible, out / "planned_sequence.gif", cfg.progress)
        if gif:
            print(f"[demo] animated the top plan of a held-out assembly -> {gif}", file=stream)
    return {"report": rep.to_dict(), "network_report": nrep.to_dict(), "episodes": asdict(episodes),
            "gif": str(gif) if gif else None}


def _write_gif(pol, records, path: Path, progress: bool = False) -> Path | None:
    """The top plan of the largest record whose plan replays, as an animated GIF."""
    from asp_gym.sim.animation import render_sequence_gif

    for rec in sorted(records, key=lambda r: -r.num_parts)[:10]:
        plans = pol.plan(rec.assembly, max_sequences=1)
        if plans and rec.solution.table.is_valid_sequence(plans[0].sequence):
            return render_sequence_gif(rec.assembly, plans[0].sequence, path, robot=pol.robot,
                                       table=rec.solution.table, progress=progress)
    return None
