"""The Graph Assembly Network's forward + backward before and after a change of agents/model.py (issue 23),
measured in one process so that both codes see the same load.

The network code of ``--before`` (its ``agents/model.py``, read with ``git show``) is loaded as a module
next to this checkout's; both networks hold the same weights. Alternating batch by batch (``--repeats``
passes), it times on one torch thread, in process CPU seconds (wall seconds too):

* **BC batches**: ``train_bc``'s 256-state batches of whole assemblies (``StateDataset.batches``), forward,
  loss-free backward (sum of logits), train mode (dropout on);
* **RL minibatches**: 512 states of 200 assemblies, run once per assembly size as the RL extractor does
  (:func:`agents.rl.extractor.embed_by_size`);
* **rollout inference**: 16 states of 16 assemblies, eval mode under ``torch.inference_mode`` with the
  state-independent surface embeddings given (as the RL extractor's cache gives them);
* **behaviour cloning**: ``agents.train_bc`` (no validity model) for ``--bc-epochs`` epochs on
  ``--bc-assemblies`` flat assemblies with each code, seed 0, and with the "before" code and seed 1 as the
  yardstick of noise: the loss curves and the training samples per second;

on the flat level (``flat-v0`` train) and the 3D level (``frames3d-v0`` train), and the largest difference of
the two codes' float32 logits there. (MaskablePPO runs with the extractor's network class switched were measured
here until session 10, ``profile_model_rl.*``; today's RL inference cache, :mod:`agents.rl.shared_cache`, calls
the network in ways the old class does not offer, so the old RL cost is now measured with the old tree whole:
:mod:`benchmarks.training_speed`.)

Prints and saves ``benchmarks/results/profile_model.{json,md}`` (``--quick``: ``profile_model_quick.*``,
``--name N``: ``profile_model_N.*``).

Run::

    .venv/bin/python -m benchmarks.profile_model --before 2670a95
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
import types
from dataclasses import dataclass
from pathlib import Path

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/profile_model.py: run it from the repository root as "
                     "`python -m benchmarks.profile_model`") from None

ROOT = Path(__file__).resolve().parents[1]
LEVELS = {"flat": "flat-v0", "frames3d": "frames3d-v0"}


@dataclass
class Args:
    """Budget of the comparison.

    :param before: git revision whose agents/model.py is the "before" network.
    :param data: a flat expert dataset directory (empty: the ``flat-v0`` suite's train split); the 3D level
        always reads ``frames3d-v0`` train.
    :param levels: levels whose batches are timed (``flat``, ``frames3d``).
    :param assemblies: feasible training assemblies per level the batches are made of.
    :param batches: batches of each kind per level and pass.
    :param repeats: passes over the batches (the first is a warm-up and not counted).
    :param bc_assemblies: flat assemblies of the behaviour-cloning runs (0: no BC runs).
    :param bc_epochs: epochs of each behaviour-cloning run.
    :param seed: seed of the weights, the batches and the RL runs.
    :param results_dir: where the result files go (default benchmarks/results).
    :param name: result files ``profile_model_<name>.*``.
    :param quick: tiny budgets (smoke test).
    """

    before: str = "2670a95"
    data: str = ""
    levels: tuple[str, ...] = ("flat", "frames3d")
    assemblies: int = 400
    batches: int = 6
    repeats: int = 4
    bc_assemblies: int = 150
    bc_epochs: int = 4
    seed: int = 0
    results_dir: str = ""
    name: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        unknown = sorted(set(self.levels) - set(LEVELS))
        if unknown:
            raise SystemExit(f"--levels: {unknown} are not among {sorted(LEVELS)}")
        if self.quick:
            self.assemblies, self.batches, self.repeats = 40, 1, 2
            self.bc_assemblies, self.bc_epochs = 20, 1


def old_model_module(rev: str) -> types.ModuleType:
    """agents/model.py of git revision ``rev``, imported as a module of its own (it imports this checkout's
    agents.graph_data and agents.model_config)."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:agents/model.py"], check=True,
                             capture_output=True, text=True).stdout
    except subprocess.CalledProcessError as err:
        raise SystemExit(f"--before {rev}: git cannot show agents/model.py at that revision "
                         f"({err.stderr.strip()})") from None
    mod = types.ModuleType("agents_model_before")
    mod.__file__ = f"{rev}:agents/model.py"
    sys.modules[mod.__name__] = mod
    exec(compile(src, mod.__file__, "exec"), mod.__dict__)  # noqa: S102 - the project's own code at a revision
    return mod


def _batches(level: str, args: Args, network) -> dict[str, list]:
    import numpy as np

    from agents.graph_data import AssemblyTensors, collate
    from agents.samples import build_samples

    records = _feasible(level, args, args.assemblies)
    feats = network.features
    samples = build_samples(records, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    bc = list(samples.batches(256, shuffle=True, rng=rng, features=feats))[: args.batches]
    tensors = [AssemblyTensors.from_assembly(r.assembly) for r in records]
    rl, rollout = [], []
    for _ in range(args.batches):
        for out, n_graphs, n_states in ((rl, 200, 512), (rollout, 16, 16)):
            chosen = rng.choice(len(tensors), min(n_graphs, len(tensors)), replace=False)
            gi = rng.integers(0, len(chosen), n_states) if n_states > len(chosen) else np.arange(n_states)
            states = [int(rng.integers(0, 2 ** tensors[chosen[g]].num_parts)) for g in gi]
            out.append(collate([tensors[i] for i in chosen], gi, states, features=feats))
    return {"bc": bc, "rl": rl, "rollout": rollout}


def _feasible(level: str, args: Args, n: int) -> list:
    """The first ``n`` feasible records of the level's data."""
    import experts

    data = experts.load_dataset(args.data) if level == "flat" and args.data else \
        experts.load_suite(LEVELS[level], "train", progress=False)
    return [r for r in data[: 3 * n] if r.feasible][:n]


def _step(kind: str, net):
    """The timed call of a batch kind: a function of the batch."""
    import torch

    from agents.rl.extractor import embed_by_size

    def bc(b):
        net.forward_dense(b).sum().backward()

    def rl(b):
        net.head(embed_by_size(net, b)).sum().backward()

    shared: dict[int, torch.Tensor] = {}  # the extractor's cache: the surfaces of an assembly once per episode

    def rollout(b):
        with torch.inference_mode():
            if id(b) not in shared:
                shared[id(b)] = net.shared_surfaces(b)
            net.embed_dense(b, shared[id(b)])

    return {"bc": bc, "rl": rl, "rollout": rollout}[kind]


def time_level(level: str, args: Args, old_mod) -> dict:
    """CPU and wall milliseconds per batch of each kind, before and after, alternating batch by batch."""
    import torch

    from agents.model import GraphAssemblyNetwork, network_config

    cfg = network_config("relational", **({} if level == "flat" else {"features": {"level": level}}))
    torch.manual_seed(args.seed)
    new = GraphAssemblyNetwork(cfg)
    old = old_mod.GraphAssemblyNetwork(cfg)
    old.load_state_dict(new.state_dict())
    batches = _batches(level, args, cfg)
    out: dict = {"num_parameters": new.num_parameters()}
    for kind, bs in batches.items():
        mode = kind == "bc" or kind == "rl"
        nets = {"before": old.train(mode), "after": new.train(mode)}
        steps = {name: _step(kind, net) for name, net in nets.items()}
        cpu: dict[str, list[float]] = {name: [] for name in nets}
        wall: dict[str, list[float]] = {name: [] for name in nets}
        for rep in range(args.repeats):
            for b in bs:
                for name, fn in steps.items():
                    c, w = time.process_time(), time.perf_counter()
                    fn(b)
                    if rep:
                        cpu[name].append(time.process_time() - c)
                        wall[name].append(time.perf_counter() - w)
        with torch.no_grad():
            old.eval(), new.eval()
            diff = max(float((old.forward_dense(b) - new.forward_dense(b))[b.part_mask].abs().max()) for b in bs)
        out[kind] = {"states": sum(b.num_states for b in bs) / len(bs),
                     "assemblies": sum(b.x_surface.shape[0] for b in bs) / len(bs), "max_abs_logit_diff": diff,
                     **{name: {"cpu_ms_median": 1000 * statistics.median(cpu[name]), "cpu_ms_min": 1000 * min(cpu[name]),
                               "wall_ms_median": 1000 * statistics.median(wall[name])} for name in nets}}
    return out


def time_bc(args: Args, old_mod) -> dict:
    """``agents.train_bc`` loss curves and samples per second with each code (``agents.train``'s network class
    switched): before and after with seed 0, before with seed 1 (how far another seed moves the curve)."""
    import agents
    import agents.train as tr

    new_cls = tr.GraphAssemblyNetwork
    records = _feasible("flat", args, args.bc_assemblies)
    runs = {}
    try:
        for name, cls, seed in (("before", old_mod.GraphAssemblyNetwork, 0), ("after", new_cls, 0),
                                ("before, seed 1", old_mod.GraphAssemblyNetwork, 1)):
            tr.GraphAssemblyNetwork = cls
            cfg = agents.TrainConfig(epochs=args.bc_epochs, patience=None, seed=seed, progress=False)
            info = agents.train_bc(records, train=cfg, validity=False).train_info
            hist = info["history"]
            runs[name] = {"train_loss": [h["train_loss"] for h in hist], "val_loss": [h["val_loss"] for h in hist],
                          "samples_per_s": info["num_train_samples"] * len(hist) / info["train_seconds"]}
    finally:
        tr.GraphAssemblyNetwork = new_cls
    return runs


def run(args: Args) -> dict:
    from agents.runtime import torch_threads

    old_mod = old_model_module(args.before)
    load0 = os.getloadavg()
    with torch_threads(1):
        levels = {level: time_level(level, args, old_mod) for level in args.levels}
        bc = time_bc(args, old_mod) if args.bc_assemblies else {}
    return {"before": args.before, "levels": levels, "bc": bc, "threads": 1,
            "load_average": {"start": load0, "end": os.getloadavg()}, "cpu_count": os.cpu_count()}


KINDS = {"bc": "BC batch (train mode, fwd + bwd)", "rl": "RL minibatch by size (fwd + bwd)",
         "rollout": "rollout inference (16 states, surfaces given)"}


def report(args: Args, res: dict) -> tuple[str, None]:
    la = res["load_average"]
    lines = [f"# The network's forward and backward: `{res['before']}` (before) against this checkout (after)", "",
             f"One process, one torch thread, the two codes alternating batch by batch with the same weights. "
             f"Load average (1, 5, 15 min) at the start {tuple(round(x, 2) for x in la['start'])}, at the end "
             f"{tuple(round(x, 2) for x in la['end'])}, on {res['cpu_count']} cores: wall times are inflated by "
             f"the load, CPU times less so (medians over the batches).", ""]
    rows = []
    for level, r in res["levels"].items():
        for kind, label in KINDS.items():
            k = r[kind]
            b, a = k["before"], k["after"]
            rows.append([level, label, f"{k['states']:.0f} / {k['assemblies']:.0f}", f"{b['cpu_ms_median']:.1f}",
                         f"{a['cpu_ms_median']:.1f}", f"{b['cpu_ms_median'] / a['cpu_ms_median']:.2f}x",
                         f"{b['wall_ms_median']:.1f} -> {a['wall_ms_median']:.1f}", f"{k['max_abs_logit_diff']:.1e}"])
    lines.append(C.md_table(["level", "batch", "states / assemblies", "before CPU ms", "after CPU ms", "speed-up",
                             "wall ms", "max logit diff (float32)"], rows, "llrrrrrr"))
    if res["bc"]:
        lines += ["", f"`agents.train_bc` without a validity model, {args.bc_epochs} epochs on {args.bc_assemblies} flat "
                      "assemblies, one process (loss per epoch; training samples per second):", ""]
        brows = [[name, ", ".join(f"{x:.4f}" for x in r["train_loss"]), ", ".join(f"{x:.4f}" for x in r["val_loss"]),
                  f"{r['samples_per_s']:.0f}"] for name, r in res["bc"].items()]
        lines.append(C.md_table(["code", "train loss", "validation loss", "samples / s"], brows, "lllr"))
    return "\n".join(lines), None


def main(argv=None):
    return C.run_benchmark("benchmarks.profile_model", Args, argv, __doc__.splitlines()[0], run, report)


if __name__ == "__main__":
    main()
