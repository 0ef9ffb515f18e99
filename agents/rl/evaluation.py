"""Batched held-out evaluation of RL policies (:func:`evaluate_rl`): one greedy episode per assembly,
the episodes stepped in lockstep so that the policy acts on batches."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from typing import Any

from agents.evaluation import EpisodeStats

__all__ = ["evaluate_rl"]


def evaluate_rl(policy, assemblies: Sequence, *, env_kwargs: dict[str, Any] | None = None,
                batch_size: int = 256) -> EpisodeStats:
    """One greedy episode per assembly, stepped in lockstep so the policy acts on batches.

    Gives the same episodes as :func:`agents.evaluate` with ``assemblies=`` (deterministic policies), in a
    fraction of the time for a network policy.

    :param policy: an :class:`~agents.rl.RLPolicy` (or any object with ``act_batch(observations, infos)``
        or ``act(obs, info)``).
    :param assemblies: the episodes' assemblies (or records with their tables).
    :param env_kwargs: env arguments (observation options; ``assemblies`` is ignored).
    :param batch_size: episodes stepped together.

    The episodes run in the env of the assemblies' level (``AssemblySeq-v0``, or ``AssemblySeq3D-v0`` for 3D
    assemblies).
    """
    from agents.rl.inputs3d import env_class, items_level

    items = list(assemblies)
    kw = {k: v for k, v in (env_kwargs or {}).items() if k not in ("assemblies", "pool_size", "pool_workers",
                                                                   "pool_seed", "render_mode")}
    t0 = time.perf_counter()
    make = env_class(items_level(items, "evaluate_rl"))
    envs = [make(**kw) for _ in range(min(batch_size, len(items)))]
    act_batch = getattr(policy, "act_batch", None)
    queue = iter(range(len(items)))
    active: dict[int, tuple[int, dict, dict]] = {}  # env slot -> (item index, obs, info)
    steps = [0] * len(items)
    outcome: list[tuple[int, bool, str | None]] = [None] * len(items)  # type: ignore[list-item]
    act_time, act_calls = 0.0, 0

    def start(slot: int) -> None:
        i = next(queue, None)
        if i is None:
            return
        obs, info = envs[slot].reset(options={"assembly": items[i]})
        active[slot] = (i, obs, info)

    for slot in range(len(envs)):
        start(slot)
    while active:
        slots = sorted(active)
        ta = time.perf_counter()
        if callable(act_batch):
            actions = act_batch([active[s][1] for s in slots], [active[s][2] for s in slots])
        else:
            actions = [policy.act(active[s][1], active[s][2]) for s in slots]
        act_time += time.perf_counter() - ta
        act_calls += 1
        for s, a in zip(slots, actions, strict=True):
            i = active[s][0]
            obs, _, term, trunc, info = envs[s].step(int(a))
            steps[i] += 1
            if term or trunc:
                failure = info.get("failure") or (None if info.get("is_success") else "truncated")
                outcome[i] = (int(info["num_parts"]), bool(info.get("is_success")), failure)
                del active[s]
                start(s)
            else:
                active[s] = (i, obs, info)
    return _episode_stats(outcome, steps, time.perf_counter() - t0, 1000.0 * act_time / max(act_calls, 1))


def _episode_stats(outcome, steps, seconds: float, act_ms: float) -> EpisodeStats:
    k = max(len(outcome), 1)
    per: dict[int, Counter] = {}
    failures: Counter[str] = Counter()
    for n, ok, failure in outcome:
        c = per.setdefault(n, Counter())
        c["episodes"] += 1
        if ok:
            c["success"] += 1
        else:
            failures[failure or "unknown"] += 1
            c["dead_end" if failure == "dead_end" else "invalid"] += 1
    tot = sum(per.values(), Counter())
    by_size = {n: {"episodes": c["episodes"], "success_rate": c["success"] / c["episodes"],
                   "dead_end_rate": c["dead_end"] / c["episodes"], "invalid_rate": c["invalid"] / c["episodes"]}
               for n, c in sorted(per.items())}
    return EpisodeStats(episodes=len(outcome), success_rate=tot["success"] / k, dead_end_rate=tot["dead_end"] / k,
                        invalid_rate=tot["invalid"] / k, mean_steps=sum(steps) / k, failures=dict(failures),
                        by_size=by_size, seconds=seconds, mean_act_ms=act_ms)
