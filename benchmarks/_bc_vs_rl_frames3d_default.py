"""The default planner's jobs of :mod:`benchmarks.bc_vs_rl_frames3d`: what ``agents.train_bc(train)`` gives a
user on the 3D level, beside MaskablePPO and the relational network alone.

``train_bc`` with its defaults on this level: the relational network and the 3D validity model with the
set-dependent terms (GIVEN the stability rule from the geometry and the hold budget), early stopping on the val
records. The policy acts as it does by default (``BCPolicy(mode="plan")``): it plans the whole episode once, with
its own validity model and no access to the env's mask or table (model-only), and follows the plan. Evaluated by
:func:`agents.evaluate` in ``AssemblySeq3D-v0`` reset on each record with its stored table.
"""

from __future__ import annotations

import os
import time

__all__ = ["GIVEN", "job_bc_default", "row"]

GIVEN = ("demonstrations and their validity tables; GIVEN the stability rule and the hold budget; no env mask "
         "(model-only planning)")
"""What the default planner is given, next to its result."""


def job_bc_default(args, splits, seed: int, stats) -> dict:
    """``train_bc`` defaults for one seed (early stopping on val); success on val and test of its own plans.

    :param stats: :func:`benchmarks.bc_vs_rl_frames3d.stats` (an ``EpisodeStats`` as plain numbers).
    """
    import gymnasium as gym

    import agents
    import asp_gym  # noqa: F401  (registers the envs)
    from asp_gym.episodes import PooledAssembly

    train, val, test, _ = splits
    t0, load = time.perf_counter(), os.getloadavg()
    pol = agents.train_bc(train, val_dataset=val, seed=seed, epochs=args.bc_epochs, progress=args.progress,
                          num_threads=args.threads)
    wall = time.perf_counter() - t0
    env = gym.make("AssemblySeq3D-v0", max_parts=args.max_parts, robot=pol.robot)
    out = {"seed": seed, "wall_seconds": wall, "epochs": len(pol.train_info["history"]),
           "train_states": pol.train_info.get("num_train_samples"), "network": pol.config.to_dict(),
           "validity": pol.validity is not None, "mode": pol.mode, "use_action_mask": pol.use_action_mask}
    for name, items in (("val", val), ("test", test)):
        pooled = [PooledAssembly(r.assembly, r.table) for r in items]
        out[name] = stats(agents.evaluate(pol, env, assemblies=pooled))
    out["load"] = [load, os.getloadavg()]
    return out


def row(jobs: list[dict], mean_ci, per_seed) -> list[str]:
    """The report's table row of the default planner's jobs (``mean_ci`` / ``per_seed``: the report's
    formatters)."""
    tests = [j["test"] for j in jobs]
    return ["BC, `train_bc` defaults (relational + 3D validity model), plans", GIVEN, str(len(jobs)),
            mean_ci([t["success_rate"] for t in tests]), mean_ci([t["dead_end_rate"] for t in tests]),
            mean_ci([t["invalid_rate"] for t in tests]), "-",
            f"{sum(j['wall_seconds'] for j in jobs) / len(jobs):,.0f}", per_seed(tests)]
