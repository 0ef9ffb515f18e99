"""The 3D level's exact expert against brute force, and every expert sequence replayed through the env.

For natural ``AssemblySeq3D-v0`` assemblies of 3 to 7 parts (:class:`asp_gym.generator3d.FrameGenerator`), with
the validity tables of :class:`asp_gym.sim.checker3d.FramesChecker`:

* the exact expert (:func:`experts.solve_table`) against brute force (every one of the N! orders replayed one
  placement at a time through the table, :func:`experts.brute_force_replay`): the same set of complete orders,
  the same count, the same feasibility and the same largest placeable set;
* every complete order the expert finds, replayed through ``gym.make("AssemblySeq3D-v0")`` from a reset on the
  assembly: each action in the env's mask and the episode ends in success;
* the feasible share by size and by construction kind.

Writes ``benchmarks/results/frames3d_expert.{json,md}``.

Reproduce::

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.frames3d_expert            # full run
    MUJOCO_GL=egl .venv/bin/python -m benchmarks.frames3d_expert --quick    # smoke test
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

try:
    from benchmarks import _common as C
except ModuleNotFoundError as missing:  # run as a file: the benchmarks package is not on the path
    if missing.name != "benchmarks":
        raise
    raise SystemExit("benchmarks/frames3d_expert.py: run it from the repository root as "
                     "`python -m benchmarks.frames3d_expert`") from None


@dataclass
class Args:
    """Benchmark arguments (each is also a ``--flag``)."""

    assemblies: int = 300
    """natural assemblies of the 3-7 mix"""
    hold_budget: int = 1
    robot: str = "iiwa7"
    seed: int = 20
    results_dir: str = ""
    """where the result files go (default benchmarks/results)"""
    quick: bool = False
    """tiny budget (smoke test)"""

    def __post_init__(self) -> None:
        if self.quick:
            self.assemblies = 4


def _replays(env, assembly, order) -> bool:
    _, info = env.reset(options={"assembly": assembly})
    for a in order:
        if not info["action_mask"][a]:
            return False
        _, _, term, trunc, info = env.step(a)
    return bool(info["is_success"])


def run(args: Args) -> dict:
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the envs)
    import experts
    from asp_gym.episodes import PooledAssembly
    from asp_gym.generator3d import FrameGenerator
    from asp_gym.sim.checker3d import FramesChecker

    gen, rng = FrameGenerator(min_parts=3, max_parts=7), np.random.default_rng(args.seed)
    checker = FramesChecker(args.robot)
    out = {"assemblies": 0, "feasible": 0, "mismatches": 0, "sequences": 0, "table_replay_failures": 0,
           "env_replay_failures": 0, "by_size": {}, "by_kind": {}}
    for _ in range(args.assemblies):
        a, kind = gen.sample_with_kind(rng)
        table = checker.table(a, hold_budget=args.hold_budget)
        sol = experts.solve_table(table)
        complete, longest = experts.brute_force_replay(table)
        found = set(sol.sequences())
        same = (found == complete and sol.num_sequences == len(complete) and sol.feasible == bool(complete)
                and longest == max(s.bit_count() for s in sol.reachable_states()))
        out["mismatches"] += not same
        env = gym.make("AssemblySeq3D-v0", max_parts=7, hold_budget=args.hold_budget, robot=args.robot,
                       assemblies=[PooledAssembly(a, table)])
        for order in found:
            out["sequences"] += 1
            out["table_replay_failures"] += not table.is_valid_sequence(order)
            out["env_replay_failures"] += not _replays(env, a, order)
        out["assemblies"] += 1
        out["feasible"] += sol.feasible
        for key, value in (("by_size", str(a.num_parts)), ("by_kind", kind)):
            cell = out[key].setdefault(value, {"assemblies": 0, "feasible": 0})
            cell["assemblies"] += 1
            cell["feasible"] += sol.feasible
    print(f"[frames3d_expert] {out['assemblies']} assemblies, {out['mismatches']} mismatches, "
          f"{out['sequences']} sequences, {out['env_replay_failures']} env replay failures", flush=True)
    return out


def report(args: Args, res: dict):
    rows = [[k, v["assemblies"], v["feasible"], f"{100 * v['feasible'] / v['assemblies']:.0f}%"]
            for k, v in sorted(res["by_size"].items(), key=lambda kv: int(kv[0]))]
    kinds = [[k, v["assemblies"], v["feasible"], f"{100 * v['feasible'] / v['assemblies']:.0f}%"]
             for k, v in sorted(res["by_kind"].items())]
    lines = [
        "# The 3D level's exact expert against brute force",
        "",
        f"{res['assemblies']} natural `AssemblySeq3D-v0` assemblies of 3-7 parts (seed {args.seed}, robot {args.robot}, "
        f"hold budget {args.hold_budget}), {res['feasible']} feasible. The expert's complete orders, their count, "
        f"feasibility and the largest placeable set differ from brute force over all N! orders on "
        f"**{res['mismatches']}** assemblies. Of the {res['sequences']:,} complete orders the expert finds, "
        f"{res['table_replay_failures']} fail to replay through the table and **{res['env_replay_failures']}** fail "
        "to replay through `gym.make(\"AssemblySeq3D-v0\")` (every action in the env's mask, success at the end).",
        "",
        C.md_table(["parts", "assemblies", "feasible", "share"], rows, align="rrrr"),
        "",
        C.md_table(["construction kind", "assemblies", "feasible", "share"], kinds, align="lrrr"),
    ]
    return "\n".join(lines), None


def main(argv=None) -> dict:
    return C.run_benchmark("benchmarks.frames3d_expert", Args, argv, __doc__.split("\n\n")[0], run, report)


if __name__ == "__main__":
    main()
