"""Where behaviour-cloning time goes (issue 23): data loading, collate, forward, backward, optimiser,
validation and the learned validity model's fit, per torch thread setting.

Prints and saves ``benchmarks/results/profile_training.{json,md}`` (``--quick``: ``profile_training_quick.*``,
``--name N``: ``profile_training_N.*``; ``--results-dir`` redirects them). For each thread count of ``--threads`` (alternating, ``--repeats``
times, in one process, so that every setting sees the same load) it runs ``--steps`` training steps of the
default network exactly as :func:`agents.train.train_network` does (seeded shuffle, Adam, the thesis loss)
and times each phase, in wall-clock and in process CPU seconds. CPU seconds say what the code costs; wall
seconds say what a user waits for on a shared machine, where extra intra-op threads wait on busy cores. The
validity model is fitted with ``--validity-steps`` optimiser steps per thread setting (its default fit runs
at least ``ValidityModelConfig.min_steps``; the table scales that).

Run::

    .venv/bin/python -m benchmarks.profile_training

An RL profile, if any, lives in its own script; :func:`profile_bc` is this one's unit.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/profile_training.py: run it from the repository root as "
                     "`python -m benchmarks.profile_training`") from None


@dataclass
class Args:
    """Budget of the profile.

    :param data: an expert dataset directory (empty: generate ``--generate`` assemblies under ``--out``).
    :param out: job directory (the generated dataset).
    :param generate: assemblies generated when ``--data`` is empty (3-7 parts, the default mix).
    :param num_assemblies: feasible assemblies trained on (a seeded size-stratified subset).
    :param variant: the network (``relational``: the default planner's).
    :param steps: training steps timed per thread setting and repeat.
    :param validation_assemblies: assemblies of the timed validation pass (train_bc holds out 10%).
    :param threads: torch intra-op thread counts compared.
    :param repeats: alternations over the thread counts.
    :param validity_steps: optimiser steps of the timed validity-model fit per thread setting.
    :param seed: seed of the subset, the shuffle and the weights.
    :param results_dir: where the result files go (default benchmarks/results).
    :param name: result files ``profile_training_<name>.*`` (e.g. before and after a change).
    :param quick: tiny budgets (smoke test).
    """

    data: str = ""
    out: str = "runs/profile_training"
    generate: int = 1400
    num_assemblies: int = 1200
    variant: str = "relational"
    steps: int = 10
    validation_assemblies: int = 120
    threads: tuple[int, ...] = (1, 2)
    repeats: int = 2
    validity_steps: int = 300
    seed: int = 0
    results_dir: str = ""
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.generate, self.num_assemblies, self.steps, self.repeats, self.validity_steps = 40, 30, 3, 1, 5
            self.validation_assemblies = 5


PHASES = ("collate", "forward", "backward", "optimizer")
"""The timed phases of one training step (forward includes the loss)."""


class _Clock:
    """Wall and process-CPU seconds accumulated per phase."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._t = (0.0, 0.0)

    def start(self) -> None:
        self._t = (time.perf_counter(), time.process_time())

    def lap(self, phase: str) -> None:
        w, c = time.perf_counter(), time.process_time()
        self.wall[phase] = self.wall.get(phase, 0.0) + w - self._t[0]
        self.cpu[phase] = self.cpu.get(phase, 0.0) + c - self._t[1]
        self._t = (w, c)


def profile_bc(samples, network, train, steps: int, validation=None) -> dict:
    """Time ``steps`` training steps of a fresh ``network`` on ``samples`` (a
    :class:`~agents.samples.StateDataset`) with ``train``'s batch size, learning rate, loss weight, seed and
    threads, phase by phase, then one validation pass (:func:`agents.train.evaluate_loss`) over
    ``validation`` (default: ``samples``).

    :returns: ``{"wall": {phase: s}, "cpu": {phase: s}, "states": n, "steps": k, "states_per_s": ...,
        "cpu_states_per_s": ..., "threads": ...}``.
    """
    import torch

    from agents.model import GraphAssemblyNetwork
    from agents.runtime import torch_threads
    from agents.train import bc_loss, evaluate_loss, make_optimizer

    clock, states, done = _Clock(), 0, 0
    with torch_threads(train.num_threads), torch.random.fork_rng(devices=[]):
        torch.manual_seed(train.seed)
        model = GraphAssemblyNetwork(network).train()
        opt = make_optimizer(model, train)
        rng, gen = np.random.default_rng(train.seed), torch.Generator().manual_seed(train.seed)
        while done < steps:
            batches = samples.batches(train.batch_size, shuffle=True, rng=rng, features=network.features, generator=gen)
            clock.start()
            for b in batches:
                clock.lap("collate")
                loss, _ = bc_loss(model.forward_dense(b), b, train.reg_weight)
                clock.lap("forward")
                opt.zero_grad(set_to_none=True)
                loss.backward()
                clock.lap("backward")
                opt.step()
                clock.lap("optimizer")
                states, done = states + b.num_states, done + 1
                if done >= steps:
                    break
        clock.start()
        val = samples if validation is None else validation
        evaluate_loss(model, val, reg_weight=train.reg_weight, seed=train.seed)
        clock.lap("validation")
        threads = torch.get_num_threads()
    step_wall = sum(clock.wall[p] for p in PHASES)
    step_cpu = sum(clock.cpu[p] for p in PHASES)
    return {"wall": clock.wall, "cpu": clock.cpu, "states": states, "steps": done, "threads": threads,
            "states_per_s": states / step_wall, "cpu_states_per_s": states / max(step_cpu, 1e-9),
            "validation_states": len(val)}


def profile_validity(records, steps: int, threads: int, seed: int) -> dict:
    """Fit the validity model with ``steps`` optimiser steps (its default config otherwise) on ``threads``
    torch threads; returns its feature and fit seconds, wall and CPU, and the default fit's step count."""
    from agents.validity_model import ValidityModelConfig, fit_validity_model

    default = ValidityModelConfig()
    cfg = replace(default, epochs=1, min_steps=steps)
    w0, c0 = time.perf_counter(), time.process_time()
    vm = fit_validity_model(records, cfg, seed=seed, num_threads=threads, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    info = vm.train_info
    per_epoch = max(1, math.ceil(info["num_pair_samples"] / default.batch_size))
    done = max(per_epoch, steps)
    return {"threads": threads, "steps": done, "wall": wall, "cpu": cpu,
            "features_wall": info["prepare_seconds"], "fit_wall": info["train_seconds"],
            "default_steps": max(default.epochs, math.ceil(default.min_steps / per_epoch)) * per_epoch,
            "num_pair_samples": info["num_pair_samples"]}


def _records(args: Args):
    import experts

    path = args.data
    if not path:
        path = str(Path(args.out) / f"data_{args.generate}_s{args.seed}")
        resume = (Path(path) / "manifest.json").exists()
        experts.generate_dataset(path, args.generate, seed=args.seed, workers=1, resume=resume, progress=False)
    return C.load_feasible(path, args.num_assemblies, args.seed)


def run(args: Args) -> dict:
    from agents.model import network_config
    from agents.samples import build_samples
    from agents.train_config import TrainConfig

    records = _records(args)
    network = network_config(args.variant)
    load0 = os.getloadavg()
    t0, c0 = time.perf_counter(), time.process_time()
    samples = build_samples(records, seed=args.seed)
    loading = {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}
    val = samples.subset(range(min(args.validation_assemblies, samples.num_assemblies)))
    bc: dict[str, list] = {str(t): [] for t in args.threads}
    validity: dict[str, list] = {str(t): [] for t in args.threads}
    for _ in range(args.repeats):
        for t in args.threads:
            tc = TrainConfig(seed=args.seed, num_threads=t, progress=False)
            bc[str(t)].append(profile_bc(samples, network, tc, args.steps, val))
            validity[str(t)].append(profile_validity(records, args.validity_steps, t, args.seed))
    return {"num_assemblies": len(records), "num_states": len(samples), "variant": args.variant,
            "data_loading": loading, "bc": bc, "validity": validity,
            "load_average": {"start": load0, "end": os.getloadavg()}, "cpu_count": os.cpu_count()}


def _best(runs: list[dict], key: str) -> dict:
    """The run with the highest ``key`` (the least disturbed by other processes)."""
    return max(runs, key=lambda r: r[key])


def report(args: Args, res: dict) -> tuple[str, None]:
    n_states = res["num_states"]
    lines = [f"# Behaviour cloning profile: {res['num_assemblies']} feasible assemblies, {n_states} states, "
             f"`{res['variant']}` network", "",
             f"Load average (1, 5, 15 min) at the start {tuple(round(x, 2) for x in res['load_average']['start'])}, "
             f"at the end {tuple(round(x, 2) for x in res['load_average']['end'])}, on {res['cpu_count']} cores. "
             f"Data loading (`build_samples`: expert states and graph tensors): "
             f"{res['data_loading']['wall']:.2f} s wall.", "",
             "Per thread setting, the least disturbed of the repeats; seconds per 1,000 training states "
             "(wall / CPU); validation per 1,000 states evaluated.", ""]
    rows = []
    for t, runs in res["bc"].items():
        r = _best(runs, "states_per_s")
        k = 1000.0 / r["states"]
        kv = 1000.0 / r["validation_states"]
        cells = [f"{r['wall'][p] * k:.3f} / {r['cpu'][p] * k:.3f}" for p in PHASES]
        total_w = sum(r["wall"][p] for p in PHASES) * k
        rows.append([t, *cells, f"{r['wall']['validation'] * kv:.3f}", f"{total_w:.3f}",
                     f"{r['states_per_s']:.0f}", f"{r['cpu_states_per_s']:.0f}",
                     ", ".join(f"{x['states_per_s']:.0f}" for x in runs)])
    lines.append(C.md_table(["threads", *PHASES, "validation", "step total", "states/s (wall)", "states/s (CPU)",
                             "states/s of each repeat"], rows, "rrrrrrrrrr"))
    lines += ["", "Learned validity model (`fit_validity_model`), the least disturbed repeat:", ""]
    vrows = []
    for t, runs in res["validity"].items():
        r = min(runs, key=lambda x: x["wall"])
        per = r["fit_wall"] / r["steps"]
        vrows.append([t, r["num_pair_samples"], f"{r['features_wall']:.2f}", r["steps"], f"{per * 1000:.2f}",
                      r["default_steps"], f"{r['features_wall'] + per * r['default_steps']:.1f}"])
    lines.append(C.md_table(["threads", "pair samples", "features s", "steps timed", "ms per step", "default steps",
                             "default fit s (est.)"], vrows, "rrrrrrr"))
    return "\n".join(lines), None


def main(argv=None):
    return C.run_benchmark("benchmarks.profile_training", Args, argv, __doc__.splitlines()[0], run, report)


if __name__ == "__main__":
    main()
