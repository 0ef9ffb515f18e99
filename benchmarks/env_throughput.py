"""Environment throughput and constraint statistics of AssemblySeq-v0 (issue: the env foundation).

Prints and saves ``benchmarks/results/env_throughput.{json,md}`` and ``env_throughput_results.png``
(``--quick``: ``env_throughput_quick.*``; ``--results-dir`` redirects them):

* env ``step()`` per second with the masked random policy (raw env and ``gym.make`` wrapped), and the
  ratio to gymnasium's ``CartPole-v1`` stepped in the same process;
* ``reset()`` per second, with cached validity tables and with fresh assemblies (table built);
* the time to build the validity table (MuJoCo IK + collision) per assembly size 3..15;
* on the default 3-7 part mix: the fraction of reachable states in which some unplaced part is masked
  out, the fraction of infeasible assemblies (brute force over all orders for N <= 7, checked against a
  subset search), the spread of the number of feasible orders, and the masked-random policy's success rate on
  feasible assemblies by size.

Run on one core::

    taskset -c 0 .venv/bin/python -m benchmarks.env_throughput
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np

import asp_gym
import experts
from asp_gym import AssemblyGenerator
from asp_gym.sim.checker import PlacementChecker

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/env_throughput.py: run it from the repository root as "
                     "`python -m benchmarks.env_throughput`") from None


@dataclass
class Args:
    """Budget of the benchmark.

    :param seed: seed of the assemblies and the policy.
    :param mix_assemblies: assemblies of the 3-7 mix for the constraint statistics.
    :param table_sizes: sizes of the validity-table timing.
    :param tables_per_size: assemblies per size of that timing.
    :param steps: env steps of the step-rate measurement.
    :param resets: resets of the reset-rate measurement.
    :param random_episodes: masked-random episodes per feasible assembly.
    :param results_dir: where the result files go (default benchmarks/results).
    :param quick: tiny budgets (smoke test).
    """

    seed: int = 0
    mix_assemblies: int = 400
    table_sizes: tuple[int, ...] = tuple(range(3, 16))
    tables_per_size: int = 30
    steps: int = 100_000
    resets: int = 2_000
    random_episodes: int = 200
    results_dir: str = ""
    quick: bool = False

    def __post_init__(self) -> None:
        if self.quick:
            self.mix_assemblies, self.table_sizes, self.tables_per_size = 20, (3, 7), 2
            self.steps, self.resets, self.random_episodes = 500, 40, 10


def masked_random_success(table, rng, episodes: int) -> float:
    wins = 0
    for _ in range(episodes):
        s = 0
        while (acts := table.valid_action_list(s)):
            s |= 1 << int(rng.choice(acts))
        wins += s == table.full_state
    return wins / episodes


def steps_per_second(env, n_steps: int, rng) -> float:
    obs, info = env.reset(seed=0)
    done_steps, t0 = 0, time.perf_counter()
    while done_steps < n_steps:
        mask = info["action_mask"]
        nz = np.flatnonzero(mask)
        a = int(nz[rng.integers(len(nz))]) if len(nz) else 0
        t_step = time.perf_counter()
        obs, r, term, trunc, info = env.step(a)
        done_steps += 1
        if term or trunc:
            # exclude reset time from the step rate
            pause = time.perf_counter()
            obs, info = env.reset()
            t0 += time.perf_counter() - pause
        del t_step
    return n_steps / (time.perf_counter() - t0)


def cartpole_steps_per_second(n_steps: int) -> float:
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    t0 = time.perf_counter()
    k = 0
    while k < n_steps:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        k += 1
        if term or trunc:
            pause = time.perf_counter()
            env.reset()
            t0 += time.perf_counter() - pause
    return n_steps / (time.perf_counter() - t0)


def run(args: Args) -> dict:
    """Every measurement, in this order (one seeded generator feeds them all in turn)."""
    rng = np.random.default_rng(args.seed)
    results: dict = {"args": asdict(args), "cpu_affinity": sorted(os.sched_getaffinity(0))}
    gen = AssemblyGenerator()
    mix = [gen.sample(rng) for _ in range(args.mix_assemblies)]
    results["mix"] = mix_statistics(mix, rng, args.random_episodes)
    results["table_build_ms"] = table_build_ms(args.table_sizes, args.tables_per_size, rng)
    results.update(step_and_reset_rates(mix[:200], args.steps, args.resets, rng))
    return results


def mix_statistics(mix: list, rng, random_episodes: int) -> dict:
    """Constraint statistics of the assemblies ``mix``: masked states, infeasible share, the spread of the
    number of feasible orders and the masked-random success (``random_episodes`` per feasible assembly), per
    size; every count of orders up to 7 parts checked against brute force."""
    checker = PlacementChecker()
    by_size: dict[int, dict[str, list]] = {}
    masked_states = total_states = 0
    brute_checked = 0
    for a in mix:
        t = checker.table(a)
        solution = experts.solve_table(t)
        n_orders = solution.num_sequences
        if a.num_parts <= 7:  # brute force over all N! orders agrees with the subset search
            assert len(experts.brute_force_sequences(t)) == n_orders
            brute_checked += 1
        d = by_size.setdefault(a.num_parts, {"orders": [], "mrand": []})
        d["orders"].append(n_orders)
        for s in solution.reachable_states():
            if s == t.full_state:
                continue
            unplaced = t.full_state & ~s
            total_states += 1
            masked_states += t.valid_actions(s) != unplaced
        if n_orders:
            d["mrand"].append(masked_random_success(t, rng, random_episodes))
    all_orders = [o for d in by_size.values() for o in d["orders"]]
    return {
        "assemblies": len(mix),
        "brute_force_checked": brute_checked,
        "masked_state_fraction": masked_states / total_states,
        "infeasible_fraction": float(np.mean([o == 0 for o in all_orders])),
        "by_size": {
            n: {
                "assemblies": len(d["orders"]),
                "infeasible_fraction": float(np.mean([o == 0 for o in d["orders"]])),
                "orders_min": int(min([o for o in d["orders"] if o] or [0])),
                "orders_median": float(np.median([o for o in d["orders"] if o] or [0])),
                "orders_max": int(max(d["orders"])),
                "masked_random_success": float(np.mean(d["mrand"])) if d["mrand"] else None,
            }
            for n, d in sorted(by_size.items())
        },
    }


def table_build_ms(sizes, per_size: int, rng) -> dict:
    """Median and p90 time [ms] to build the validity table of ``per_size`` fresh assemblies of each size."""
    table_ms = {}
    for n in sizes:
        g = AssemblyGenerator(min_parts=n, max_parts=n)
        times = []
        for _ in range(per_size):
            a = g.sample(rng)
            fresh = PlacementChecker()  # no IK cache carried over from earlier assemblies
            t0 = time.perf_counter()
            fresh.table(a)
            times.append((time.perf_counter() - t0) * 1e3)
        table_ms[n] = {"median": float(np.median(times)), "p90": float(np.percentile(times, 90))}
    return table_ms


def step_and_reset_rates(pool: list, steps: int, resets: int, rng) -> dict:
    """``step()`` per second on the assemblies ``pool`` (tables cached; raw env, ``gym.make`` wrapped, and
    CartPole-v1 for scale), ``reset()`` per second with cached tables and with fresh assemblies."""
    out: dict = {}
    raw = asp_gym.AssemblySeqEnv(assemblies=pool)
    wrapped = gym.make("AssemblySeq-v0", assemblies=pool)
    for e in (raw, wrapped.unwrapped):
        for a in pool:
            e.validity_table(a)  # warm the table cache: steps measure the MDP, not MuJoCo
    out["steps_per_s_raw"] = steps_per_second(raw, steps, rng)
    out["steps_per_s_wrapped"] = steps_per_second(wrapped, steps, rng)
    out["cartpole_steps_per_s"] = cartpole_steps_per_second(steps)
    out["ratio_to_cartpole_raw"] = out["steps_per_s_raw"] / out["cartpole_steps_per_s"]
    out["ratio_to_cartpole_wrapped"] = out["steps_per_s_wrapped"] / out["cartpole_steps_per_s"]
    t0 = time.perf_counter()
    for i in range(resets):
        wrapped.reset(seed=i)
    out["resets_per_s_cached"] = resets / (time.perf_counter() - t0)
    fresh_env = gym.make("AssemblySeq-v0")
    n_fresh = max(20, resets // 20)
    t0 = time.perf_counter()
    for i in range(n_fresh):
        fresh_env.reset(seed=10_000 + i)
    out["resets_per_s_fresh"] = n_fresh / (time.perf_counter() - t0)
    return out


def to_markdown(r: dict) -> str:
    m = r["mix"]
    metrics = [
        ("env step() / s (raw env)", f"{r['steps_per_s_raw']:,.0f}"),
        ("env step() / s (gym.make wrappers)", f"{r['steps_per_s_wrapped']:,.0f}"),
        ("CartPole-v1 step() / s (same process)", f"{r['cartpole_steps_per_s']:,.0f}"),
        ("ratio to CartPole (raw / wrapped)",
         f"{r['ratio_to_cartpole_raw']:.2f} / {r['ratio_to_cartpole_wrapped']:.2f}"),
        ("reset() / s, cached tables", f"{r['resets_per_s_cached']:,.0f}"),
        ("reset() / s, fresh assemblies (table built)", f"{r['resets_per_s_fresh']:,.1f}"),
        ("states with some unplaced part masked out", f"{m['masked_state_fraction']:.1%}"),
        (f"infeasible assemblies (3-7 mix, {m['assemblies']} assemblies)", f"{m['infeasible_fraction']:.1%}"),
    ]
    sizes = [[n, d["assemblies"], f"{d['infeasible_fraction']:.1%}",
              f"{d['orders_min']} / {d['orders_median']:.0f} / {d['orders_max']}",
              "-" if d["masked_random_success"] is None else f"{d['masked_random_success']:.1%}"]
             for n, d in m["by_size"].items()]
    tables = [[n, f"{d['median']:.1f}", f"{d['p90']:.1f}"] for n, d in r["table_build_ms"].items()]
    return "\n".join([
        C.md_table(["metric", "value"], metrics), "",
        C.md_table(["parts", "assemblies", "infeasible", "feasible orders min / median / max",
                    "masked-random success (feasible)"], sizes), "",
        C.md_table(["parts", "validity table median [ms]", "p90 [ms]"], tables)]) + "\n"


def plot(r: dict):
    plt = C.plt()
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    sizes = list(r["table_build_ms"])
    ax[0].plot(sizes, [r["table_build_ms"][n]["median"] for n in sizes], "o-", label="median")
    ax[0].plot(sizes, [r["table_build_ms"][n]["p90"] for n in sizes], "s--", label="p90")
    ax[0].axhline(10, color="grey", lw=0.8, ls=":", label="7-part target 10 ms")
    ax[0].set(xlabel="parts", ylabel="validity table build [ms]", title="MuJoCo IK + collision per assembly")
    ax[0].legend()
    bs = r["mix"]["by_size"]
    ns = list(bs)
    ax[1].bar([str(n) for n in ns], [bs[n]["masked_random_success"] or 0 for n in ns])
    ax[1].set(xlabel="parts", ylabel="success rate", ylim=(0, 1), title="masked-random policy, feasible assemblies")
    fig.tight_layout()
    return fig


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.env_throughput", Args, argv, __doc__.split("\n")[0], run,
                           lambda args, r: (to_markdown(r), {"results.png": plot(r)}))


if __name__ == "__main__":
    main()
