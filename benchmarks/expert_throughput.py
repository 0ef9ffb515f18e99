"""Expert labelling throughput, and its speed-up over brute-force replay of all N! orders.

Measures, in one process (= per core), for random natural-mix assemblies
(:class:`asp_gym.generator.AssemblyGenerator`):

1. per size 3..15: assemblies labelled per second = 1 / (validity table [MuJoCo] + exact search), with
   both parts reported separately, and the max / median labelling time per size;
2. the same rate on the default 3-7 dataset mix;
3. per size 3..8: the speed-up of the exact search over brute-force replay of all N! orders, one
   placement at a time, through the pure core (``ValidityTable.is_valid``), both for the search alone and
   end to end (table + search vs table + brute force); for small N also through the env
   (``gym.make("AssemblySeq-v0")``) and through the direct MuJoCo check of every placement
   (:meth:`PlacementChecker.check_direct`, what a simulator without the cached table must do; the
   thesis's data came from such an exhaustive simulation).

Writes ``benchmarks/results/expert_throughput.{json,md}`` and ``expert_throughput_{throughput,speedup}.png``
(``--quick``: ``expert_throughput_quick.*``; ``--results-dir`` redirects them).

Reproduce the published numbers::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.expert_throughput            # full run
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.expert_throughput --quick    # smoke test
"""

from __future__ import annotations

import dataclasses
import itertools
import platform
import statistics
import time
from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/expert_throughput.py: run it from the repository root as "
                     "`python -m benchmarks.expert_throughput`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    sizes: tuple[int, ...] = tuple(range(3, 16))
    """assembly sizes for the labelling rate"""
    per_size: int = 40
    """assemblies per size"""
    mix: int = 400
    """assemblies of the 3-7 mix"""
    bf_sizes: tuple[int, ...] = tuple(range(3, 9))
    """sizes for the brute-force comparison through the pure core"""
    bf_per_size: int = 8
    """assemblies per brute-force size"""
    env_sizes: tuple[int, ...] = tuple(range(3, 7))
    """sizes for the brute-force replay through the env"""
    direct_sizes: tuple[int, ...] = (3, 4)
    """sizes for the brute-force replay with a direct MuJoCo check per placement"""
    direct_per_size: int = 2
    """assemblies per direct-check size"""
    robot: str = "iiwa7"
    seed: int = 0
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""

    def __post_init__(self) -> None:
        if self.quick:
            self.sizes = (3, 5, 15)
            self.per_size, self.mix = 2, 10
            self.bf_sizes, self.bf_per_size = (3, 5), 2
            self.env_sizes, self.direct_sizes, self.direct_per_size = (3,), (3,), 1


def _bf_core(table) -> int:
    """Brute force through the pure core: replay every order, stop at its first invalid placement."""
    from experts import brute_force_sequences

    return len(brute_force_sequences(table))


def _bf_env(env, assembly) -> int:
    ok = 0
    for order in itertools.permutations(range(assembly.num_parts)):
        env.reset(options={"assembly": assembly})
        info = {}
        for a in order:
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        ok += bool(info.get("is_success"))
    return ok


def _bf_direct(checker, assembly) -> int:
    ok = 0
    for order in itertools.permutations(range(assembly.num_parts)):
        placed: list[int] = []
        for a in order:
            if not checker.is_valid_direct(assembly, placed, a):
                break
            placed.append(a)
        else:
            ok += 1
    return ok


def _label(checker, assembly) -> tuple:
    """``(table, solution, table seconds, search seconds)``: one assembly labelled, both parts timed."""
    from experts import solve_table

    t0 = time.perf_counter()
    table = checker.table(assembly)
    t1 = time.perf_counter()
    sol = solve_table(table)
    t2 = time.perf_counter()
    return table, sol, t1 - t0, t2 - t1


def run(args: Args) -> dict:
    """The three measurements in turn, every assembly drawn from one seeded generator in a fixed order."""
    from asp_gym.generator import AssemblyGenerator
    from asp_gym.sim.checker import PlacementChecker

    # --- seeding: every assembly comes from this one Generator, in a fixed order
    rng = np.random.default_rng(args.seed)
    checker = PlacementChecker(args.robot)
    gen = AssemblyGenerator(min_parts=1, max_parts=max(args.sizes))
    _label(checker, gen.generate(3, np.random.default_rng(12345)))  # warm-up (imports, first MuJoCo compile)
    per_size = _per_size(args, checker, gen, rng)
    mix = _mix(args, checker, rng)
    brute = _brute_force(args, checker, gen, rng)
    big = max(args.sizes)
    return {
        "args": dataclasses.asdict(args),
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
        "per_size": per_size,
        "mix_3_7": mix,
        "largest_size": {"size": big, "label_ms_max": per_size[big]["label_ms_max"],
                         "label_ms_median": per_size[big]["label_ms_median"]},
        "brute_force": brute,
    }


def _per_size(args: Args, checker, gen, rng) -> dict:
    """Per size of ``args.sizes``: the labelling rate, its two parts and its spread."""
    per_size = {}
    for n in args.sizes:
        tt, ts, tot, feas, orders = [], [], [], 0, []
        for _ in range(args.per_size):
            _, sol, a, b = _label(checker, gen.generate(n, rng))
            tt.append(a)
            ts.append(b)
            tot.append(a + b)
            feas += sol.feasible
            orders.append(sol.num_sequences)
        per_size[n] = {
            "assemblies": args.per_size,
            "rate_per_s": len(tot) / sum(tot),
            "table_ms_mean": 1e3 * statistics.fmean(tt),
            "search_ms_mean": 1e3 * statistics.fmean(ts),
            "search_ms_max": 1e3 * max(ts),
            "label_ms_median": 1e3 * statistics.median(tot),
            "label_ms_max": 1e3 * max(tot),
            "feasible_share": feas / len(tot),
            "orders_max": max(orders),
        }
        print(f"size {n:2d}: {per_size[n]['rate_per_s']:7.1f} asm/s  table {per_size[n]['table_ms_mean']:7.2f} ms"
              f"  search {per_size[n]['search_ms_mean']:6.3f} ms  max {per_size[n]['label_ms_max']:7.1f} ms"
              f"  feasible {per_size[n]['feasible_share']:.0%}  max orders {per_size[n]['orders_max']}")
    return per_size


def _mix(args: Args, checker, rng) -> dict:
    """The labelling rate on the default 3-7 mix."""
    from asp_gym.generator import AssemblyGenerator

    mix_gen = AssemblyGenerator(min_parts=3, max_parts=7)
    tt, ts = [], []
    for _ in range(args.mix):
        _, _, a, b = _label(checker, mix_gen.sample(rng))
        tt.append(a)
        ts.append(b)
    mix = {
        "assemblies": args.mix,
        "rate_per_s": args.mix / (sum(tt) + sum(ts)),
        "table_rate_per_s": args.mix / sum(tt),
        "search_rate_per_s": args.mix / sum(ts),
        "table_ms_mean": 1e3 * statistics.fmean(tt),
        "search_ms_mean": 1e3 * statistics.fmean(ts),
    }
    print(f"3-7 mix: {mix['rate_per_s']:.1f} asm/s per core (table alone {mix['table_rate_per_s']:.1f}/s, "
          f"search alone {mix['search_rate_per_s']:.0f}/s)")
    return mix


def _brute_force(args: Args, checker, gen, rng) -> dict:
    """Per size of ``args.bf_sizes``: the exact search against brute-force replay of all N! orders (through
    the pure core; for the smaller sizes also through the env and with a direct MuJoCo check)."""
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the env)

    env = gym.make("AssemblySeq-v0", max_parts=max(args.bf_sizes + args.env_sizes))
    brute = {}
    for n in args.bf_sizes:
        times: dict[str, list[float]] = {"table": [], "search": [], "core": [], "env": [], "direct": []}
        for i in range(args.bf_per_size):
            assembly = gen.generate(n, rng)
            table, sol, a, b = _label(checker, assembly)
            times["table"].append(a)
            times["search"].append(b)
            t0 = time.perf_counter()
            ok = _bf_core(table)
            times["core"].append(time.perf_counter() - t0)
            assert ok == sol.num_sequences, "brute force disagrees with the exact search"
            if n in args.env_sizes:
                env.unwrapped.validity_table(assembly)  # table cached: time the replay only
                t0 = time.perf_counter()
                assert _bf_env(env, assembly) == sol.num_sequences
                times["env"].append(time.perf_counter() - t0)
            if n in args.direct_sizes and i < args.direct_per_size:
                t0 = time.perf_counter()
                assert _bf_direct(checker, assembly) == sol.num_sequences
                times["direct"].append(time.perf_counter() - t0)
        brute[n] = row = _bf_row(n, args.bf_per_size, times)
        extra = f"  env x{row['speedup_vs_env']:.0f}" if times["env"] else ""
        extra += f"  direct MuJoCo x{row['speedup_vs_direct_end_to_end']:.0f}" if times["direct"] else ""
        print(f"brute force {n}: search {row['search_ms']:.3f} ms vs {row['bf_core_ms']:.2f} ms  "
              f"x{row['speedup_search']:.1f} (end to end x{row['speedup_end_to_end']:.2f}){extra}")
    env.close()
    return brute


def _bf_row(n: int, assemblies: int, times: dict[str, list[float]]) -> dict:
    """The brute-force comparison of one size from its timings [s] (``table``, ``search``, ``core``, and
    ``env`` / ``direct`` when measured)."""
    mt, ms, mc = (statistics.fmean(times[k]) for k in ("table", "search", "core"))
    row = {
        "assemblies": assemblies,
        "orders": int(np.prod(range(1, n + 1))),
        "search_ms": 1e3 * ms,
        "bf_core_ms": 1e3 * mc,
        "speedup_search": mc / ms,
        "speedup_end_to_end": (mt + mc) / (mt + ms),
    }
    if times["env"]:
        row["bf_env_ms"] = 1e3 * statistics.fmean(times["env"])
        row["speedup_vs_env"] = statistics.fmean(times["env"]) / ms
        row["speedup_vs_env_end_to_end"] = (mt + statistics.fmean(times["env"])) / (mt + ms)
    if times["direct"]:
        row["bf_direct_ms"] = 1e3 * statistics.fmean(times["direct"])
        row["speedup_vs_direct_end_to_end"] = statistics.fmean(times["direct"]) / (mt + ms)
    return row


def report(res: dict) -> tuple[str, dict]:
    """The Markdown tables and the figures of a result."""
    per_size = [[n, f"{r['rate_per_s']:.1f}", f"{r['table_ms_mean']:.2f}", f"{r['search_ms_mean']:.3f}",
                 f"{r['search_ms_max']:.3f}", f"{r['label_ms_median']:.1f}", f"{r['label_ms_max']:.1f}",
                 f"{r['feasible_share']:.0%}", r["orders_max"]] for n, r in res["per_size"].items()]
    lines = ["# Expert labelling throughput (one process = one core)", "",
             C.md_table(["parts", "asm/s", "table [ms]", "search [ms]", "search max [ms]", "label median [ms]",
                         "label max [ms]", "feasible", "max orders"], per_size, align="r" * 9)]
    m = res["mix_3_7"]

    def opt(r: dict, key: str, spec: str) -> str:
        return format(r[key], spec) if key in r else "-"

    brute = [[n, r["orders"], f"{r['search_ms']:.3f}", f"{r['bf_core_ms']:.2f}", f"{r['speedup_search']:.1f}",
              f"{r['speedup_end_to_end']:.2f}", opt(r, "bf_env_ms", ".1f"), opt(r, "speedup_vs_env", ".0f"),
              opt(r, "bf_direct_ms", ".0f"), opt(r, "speedup_vs_direct_end_to_end", ".0f")]
             for n, r in res["brute_force"].items()]
    lines += ["", f"3-7 mix ({m['assemblies']} assemblies): **{m['rate_per_s']:.1f} assemblies/s per core** "
              f"(validity table alone {m['table_rate_per_s']:.1f}/s, {m['table_ms_mean']:.2f} ms; exact search "
              f"alone {m['search_rate_per_s']:.0f}/s, {m['search_ms_mean']:.3f} ms).", "",
              f"{res['largest_size']['size']}-part assemblies: median {res['largest_size']['label_ms_median']:.1f} ms, "
              f"max {res['largest_size']['label_ms_max']:.1f} ms to label (table + count).", "",
              "## Speed-up over brute-force replay of all N! orders", "",
              C.md_table(["parts", "N!", "search [ms]", "brute force, core [ms]", "speed-up (search)",
                          "speed-up (with table)", "brute force, env [ms]", "speed-up vs env",
                          "brute force, direct MuJoCo [ms]", "speed-up vs direct"], brute, align="r" * 10)]
    lines += ["", "Speed-ups: search alone vs brute force alone; 'with table' = (table + brute force) / (table + "
              "search); 'vs direct' = brute force with a direct MuJoCo check per placement / (table + search).", ""]
    plt = C.plt()
    figs = {}

    sizes = list(res["per_size"])
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    ax.plot(sizes, [res["per_size"][n]["rate_per_s"] for n in sizes], "o-", label="table + search")
    ax.plot(sizes, [1e3 / res["per_size"][n]["table_ms_mean"] for n in sizes], "s--", label="table alone")
    ax.plot(sizes, [1e3 / res["per_size"][n]["search_ms_mean"] for n in sizes], "^--", label="search alone")
    ax.set_yscale("log")
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("assemblies / s per core")
    ax.legend()
    figs["throughput.png"] = fig
    bsizes = list(res["brute_force"])
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    ax.plot(bsizes, [res["brute_force"][n]["speedup_search"] for n in bsizes], "o-", label="search vs core replay")
    ax.plot(bsizes, [res["brute_force"][n]["speedup_end_to_end"] for n in bsizes], "s-", label="with table")
    env_n = [n for n in bsizes if "speedup_vs_env" in res["brute_force"][n]]
    if env_n:
        ax.plot(env_n, [res["brute_force"][n]["speedup_vs_env"] for n in env_n], "^-", label="search vs env replay")
    ax.set_yscale("log")
    ax.set_xlabel("parts per assembly")
    ax.set_ylabel("speed-up over all N! orders")
    ax.legend()
    figs["speedup.png"] = fig
    return "\n".join(lines), figs


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.expert_throughput", Args, argv, __doc__.split("\n\n")[0], run,
                           lambda args, res: report(res))


if __name__ == "__main__":
    main()
