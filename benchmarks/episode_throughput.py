"""Episode throughput of AssemblySeq-v0 when episodes come with their validity tables (issue 12).

Prints and saves ``benchmarks/results/episode_throughput.{json,md}`` and ``episode_throughput_rates.png``
(``--quick``: ``episode_throughput_quick.*``; ``--results-dir`` redirects them):

* a dataset-backed env, ``gym.make("AssemblySeq-v0", assemblies=experts.load_dataset(path))``, over the
  whole 20k-assembly dataset, stepped by the masked-random policy: steps per second end to end (every
  reset, every first-time preparation of an assembly and the policy included), on a freshly loaded
  dataset (cold: each assembly's record is parsed and its observation template built when it is first
  drawn) and again once every assembly has been seen (warm); and whether any validity table was built
  (MuJoCo) at reset;
* resets per second when every reset is a new assembly: from freshly loaded records (their JSON parsed at
  first use) and from records already in memory (the env's own preparation only);
* the same with the graph learners' observation (``workspace_features``, ``geometry_features``);
* a generator-backed pool (:func:`asp_gym.episodes.build_pool`): tables per second with 1 and 2 worker
  processes;
* for reference, the default env, which generates an assembly and builds its table at every reset.

Run on one core::

    taskset -c 0 .venv/bin/python -m benchmarks.episode_throughput
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

import asp_gym  # noqa: F401  (registers AssemblySeq-v0)
import experts
from asp_gym.episodes import build_pool

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/episode_throughput.py: run it from the repository root as "
                     "`python -m benchmarks.episode_throughput`") from None

TARGET_STEPS_PER_S = 20_000
TARGET_RESETS_PER_S = 5_000


@dataclass
class Args:
    """Budget of the benchmark.

    :param dataset: the expert dataset whose assemblies and tables make the pool.
    :param max_assemblies: use at most this many records (None: all).
    :param steps: masked-random env steps of each end-to-end measurement.
    :param resets: first-time resets measured (each a new assembly; at most the dataset size).
    :param pool_size: assemblies of the generator-backed pool.
    :param pool_workers: worker-process counts of its build timing.
    :param fresh_steps: env steps of the reference env that builds a table at every reset.
    :param seed: seed of the envs and the policy.
    :param results_dir: where the result files go (default benchmarks/results).
    :param quick: tiny budgets (smoke test).
    """

    dataset: str = "runs/data/default20k"
    max_assemblies: int | None = None
    steps: int = 400_000
    resets: int = 20_000
    pool_size: int = 400
    pool_workers: tuple[int, ...] = (1, 2)
    fresh_steps: int = 3_000
    seed: int = 0
    results_dir: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.steps, self.resets, self.pool_size, self.fresh_steps = 3_000, 200, 8, 60
            self.pool_workers = (1,)


def _load(args: Args):
    t0 = time.perf_counter()
    data = experts.load_dataset(args.dataset)
    if args.max_assemblies is not None:
        data = data[: args.max_assemblies]
    return data, time.perf_counter() - t0


def masked_random_steps(env, n_steps: int, seed: int) -> dict:
    """Steps per second of the masked-random policy, end to end (resets and the policy included)."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    episodes, t0, c0 = 0, time.perf_counter(), time.process_time()
    for _ in range(n_steps):
        valid = np.flatnonzero(info["action_mask"])
        a = int(valid[rng.integers(len(valid))]) if len(valid) else 0
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            obs, info = env.reset()
            episodes += 1
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"steps": n_steps, "episodes": episodes, "seconds": dt, "cpu_seconds": cpu,
            "steps_per_s": n_steps / dt, "steps_per_cpu_s": n_steps / cpu}


def first_time_resets(env, items) -> dict:
    """Resets per second (wall and CPU time), each on an item given as ``options={"assembly": item}``."""
    t0, c0 = time.perf_counter(), time.process_time()
    for item in items:
        env.reset(options={"assembly": item})
    return {"resets": len(items), "per_s": len(items) / (time.perf_counter() - t0),
            "per_cpu_s": len(items) / (time.process_time() - c0)}


def run(args: Args) -> dict:
    res: dict = {"args": asdict(args), "cpu_affinity": sorted(os.sched_getaffinity(0)),
                 "load_average": list(os.getloadavg())}
    data, load_s = _load(args)
    res["dataset"] = {"path": args.dataset, "assemblies": len(data), "load_seconds": load_s}

    # --- end to end over the whole pool: cold (fresh records), then warm
    env = gym.make("AssemblySeq-v0", assemblies=data)
    cold = masked_random_steps(env, args.steps, args.seed)
    warm = masked_random_steps(env, args.steps, args.seed + 1)
    u = env.unwrapped
    res["pool"] = {"cold": cold, "warm": warm, "tables_built_at_reset": 0 if u._checker is None else None,
                   "mujoco_checker_created": u._checker is not None,
                   "assemblies_seen": u.episode_pool.num_resolved}

    # --- resets: each a new assembly (fresh records, then records already parsed), then seen ones
    k = min(args.resets, len(data))
    fresh, _ = _load(args)
    items = list(fresh)[:k]
    res["resets_fresh_records"] = first_time_resets(gym.make("AssemblySeq-v0", assemblies=fresh), items)
    res["resets_parsed_records"] = first_time_resets(gym.make("AssemblySeq-v0", assemblies=fresh), items)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(k):
        env.reset()  # drawn from the pool the cold and warm runs have prepared
    res["resets_seen"] = {"resets": k, "per_s": k / (time.perf_counter() - t0),
                          "per_cpu_s": k / (time.process_time() - c0)}

    # --- the graph learners' observation
    gdata, _ = _load(args)
    genv = gym.make("AssemblySeq-v0", assemblies=gdata, workspace_features=True, geometry_features=True)
    gitems = list(gdata)[:k]
    res["geometry"] = {"resets_fresh_records": first_time_resets(genv, gitems)}
    res["geometry"]["cold"] = masked_random_steps(genv, args.steps // 4, args.seed + 2)

    # --- a generator-backed pool built up front in worker processes
    pools = {}
    for workers in args.pool_workers:
        t0 = time.perf_counter()
        pool = build_pool(args.pool_size, seed=args.seed, workers=workers)
        dt = time.perf_counter() - t0
        pools[str(workers)] = {"seconds": dt, "tables_per_s": args.pool_size / dt}
    penv = gym.make("AssemblySeq-v0", assemblies=pool)
    res["generated_pool"] = {"assemblies": args.pool_size, "build": pools,
                             "steps": masked_random_steps(penv, args.steps // 4, args.seed + 3)}

    # --- reference: a fresh assembly and a MuJoCo table at every reset
    res["fresh_generator"] = masked_random_steps(gym.make("AssemblySeq-v0"), args.fresh_steps, args.seed + 4)
    res["targets"] = {"steps_per_s": TARGET_STEPS_PER_S, "resets_per_s": TARGET_RESETS_PER_S}
    return res


def _rate(d: dict, key: str) -> str:
    return f"{d[key]:,.0f} / {d[key.replace('_s', '_cpu_s')]:,.0f}"


def to_markdown(r: dict) -> str:
    p, d, g = r["pool"], r["dataset"], r["generated_pool"]
    ok = "yes" if not p["mujoco_checker_created"] else "no"
    lines = [
        f"Masked-random policy, `gym.make`-wrapped env, one process (CPU affinity {r['cpu_affinity']}; load "
        f"average at the start {r['load_average'][0]:.1f}). Rates are given per second of wall time / per second "
        "of this process's CPU time (the machine is shared; the CPU-time rate is what one core gives).", "",
        C.md_table(["measurement", "wall / CPU", "target"], [
            (f"dataset `{d['path']}`: assemblies, load time", f"{d['assemblies']:,}, {d['load_seconds']:.1f} s", "-"),
            (f"steps/s end to end over the dataset pool, cold (fresh records; {p['cold']['steps']:,} steps, "
             f"{p['cold']['episodes']:,} episodes)", _rate(p["cold"], "steps_per_s"), f">= {TARGET_STEPS_PER_S:,}"),
            ("steps/s end to end over the dataset pool, warm", _rate(p["warm"], "steps_per_s"),
             f">= {TARGET_STEPS_PER_S:,}"),
            ("assemblies prepared by those runs", f"{p['assemblies_seen']:,}", "-"),
            ("no validity table built at reset (no MuJoCo checker created)", ok, "yes"),
            ("resets/s, each a new assembly, records fresh from disk (JSON parsed at first use)",
             _rate(r["resets_fresh_records"], "per_s"), f">= {TARGET_RESETS_PER_S:,}"),
            ("resets/s, each a new assembly for the env, records already parsed",
             _rate(r["resets_parsed_records"], "per_s"), f">= {TARGET_RESETS_PER_S:,}"),
            ("resets/s, assemblies the env has prepared", _rate(r["resets_seen"], "per_s"), "-"),
            ("graph-learner observation (geometry): resets/s, new assemblies, fresh records",
             _rate(r["geometry"]["resets_fresh_records"], "per_s"), "-"),
            ("graph-learner observation (geometry): steps/s end to end, cold",
             _rate(r["geometry"]["cold"], "steps_per_s"), "-"),
            (f"generated pool of {g['assemblies']}: tables/s with " + " / ".join(g["build"]) + " worker processes (wall)",
             " / ".join(f"{b['tables_per_s']:,.0f}" for b in g["build"].values()), "-"),
            ("generated pool: steps/s end to end", _rate(g["steps"], "steps_per_s"), "-"),
            ("reference: default env, a fresh assembly and MuJoCo table at every reset: steps/s",
             _rate(r["fresh_generator"], "steps_per_s"), "-"),
        ]),
    ]
    return "\n".join(lines) + "\n"


def plot(r: dict):
    plt = C.plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    labels = ["dataset pool\ncold", "dataset pool\nwarm", "geometry obs\ncold", "generated\npool", "table at\nevery reset"]
    runs = [r["pool"]["cold"], r["pool"]["warm"], r["geometry"]["cold"], r["generated_pool"]["steps"], r["fresh_generator"]]
    x = np.arange(len(labels))
    ax[0].bar(x - 0.2, [d["steps_per_s"] for d in runs], 0.4, label="per wall second")
    ax[0].bar(x + 0.2, [d["steps_per_cpu_s"] for d in runs], 0.4, label="per CPU second")
    ax[0].set_xticks(x, labels)
    ax[0].axhline(TARGET_STEPS_PER_S, color="grey", ls=":", label=f"target {TARGET_STEPS_PER_S:,}")
    ax[0].set(ylabel="env steps / s (end to end)", yscale="log", title="masked-random episodes, one process")
    ax[0].legend(fontsize=8)
    rl = ["new, fresh records", "new, parsed records", "prepared"]
    rd = [r["resets_fresh_records"], r["resets_parsed_records"], r["resets_seen"]]
    x = np.arange(len(rl))
    ax[1].bar(x - 0.2, [d["per_s"] for d in rd], 0.4, label="per wall second")
    ax[1].bar(x + 0.2, [d["per_cpu_s"] for d in rd], 0.4, label="per CPU second")
    ax[1].set_xticks(x, rl)
    ax[1].axhline(TARGET_RESETS_PER_S, color="grey", ls=":", label=f"target {TARGET_RESETS_PER_S:,}")
    ax[1].set(ylabel="reset() / s", title="resets of the dataset-backed env")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.episode_throughput", Args, argv, __doc__.split("\n")[0], run,
                           lambda args, r: (to_markdown(r), {"rates.png": plot(r)}))


if __name__ == "__main__":
    main()
