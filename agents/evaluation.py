"""Evaluation: policies acting in the env, and planners against the expert on labelled records.

* :func:`evaluate` runs any policy (``act(obs, info) -> int``) for episodes of ``AssemblySeq-v0`` and
  counts successes, dead ends and invalid actions (:class:`EpisodeStats`);
* :func:`evaluate_records` plans every feasible record (:func:`agents.plan` with a
  :class:`~agents.bc_policy.BCPolicy`'s scorer, or any :class:`~agents.step_scores.StepScorer`) and
  computes, per assembly size, the thesis's sequence-prediction metrics (Sec. 5.2.1,
  :class:`PlanningReport`):

* step-by-step PR AUC over all expert states (every real part node of every state on some complete
  expert sequence; targets = expert actions);
* complete-sequence IR PR AUC and Precision@k of the planned sequences (Algorithm 1, threshold 0.5 by
  default) against the expert's complete sequences;

plus the planning time per assembly and, optionally, whether the top-ranked planned sequence succeeds
when replayed through ``AssemblySeq-v0`` (or through the record's validity table, the same pure core).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents import metrics as M
from agents.search import SearchConfig, plan
from agents.step_scores import NetworkScorer, Pruned, StepScorer, TableMask

__all__ = ["EpisodeStats", "evaluate", "PlanningReport", "evaluate_records", "replay_sequence", "StepErrors"]


@dataclass
class PlanningReport:
    """Metrics of one evaluation (see :func:`evaluate_records`).

    :param by_size: ``{n: {...}}`` with ``num_assemblies``, ``seq_auc``, ``seq_auc_pooled``, ``step_auc``,
        ``p_at_k`` (dict), ``p_at_k_count``, ``top1_hit_rate``, ``replay_success``, ``plan_ms_median``,
        ``plan_ms_p90``, ``mean_retrieved``, ``mean_relevant``, ``no_sequence_rate`` and, with step metrics,
        the step-level error breakdown at the planner threshold over the expert states:
        ``missed_expert_rate`` (expert actions below the threshold), ``dead_end_pass_rate`` (valid actions
        that lead to a dead end, passing it) and ``invalid_pass_rate`` (invalid actions passing it).
    :param step_auc_macro: macro average of the per-size step AUCs.
    :param seq_auc_macro: macro average of the per-size complete-sequence AUCs.
    :param replay_success: overall fraction of assemblies whose top-ranked sequence succeeded.
    :param curves: ``{n: (precision list, recall list)}`` pooled IR PR curves (for plotting).
    :param seconds: wall time [s].
    """

    by_size: dict[int, dict[str, Any]] = field(default_factory=dict)
    step_auc_macro: float = float("nan")
    seq_auc_macro: float = float("nan")
    replay_success: float | None = None
    curves: dict[int, tuple[list[float], list[float]]] = field(default_factory=dict)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return M.as_jsonable({
            "by_size": self.by_size, "step_auc_macro": self.step_auc_macro, "seq_auc_macro": self.seq_auc_macro,
            "replay_success": self.replay_success, "seconds": self.seconds,
        })


def replay_sequence(env, assembly, sequence: Sequence[int]) -> tuple[bool, str | None]:
    """Reset ``env`` on ``assembly`` and step ``sequence``; returns ``(success, failure reason)``."""
    obs, info = env.reset(options={"assembly": assembly})
    for a in sequence:
        obs, _, term, trunc, info = env.step(int(a))
        if term or trunc:
            break
    return bool(info.get("is_success")), info.get("failure")


@dataclass
class EpisodeStats:
    """Outcome of :func:`evaluate`.

    :param episodes: number of episodes run.
    :param success_rate: fraction of episodes that placed every part.
    :param dead_end_rate: fraction that ended with a valid placement leaving no valid action.
    :param invalid_rate: fraction that ended with an invalid action (any other failure).
    :param mean_steps: mean number of env steps per episode.
    :param failures: count of each ``info["failure"]`` reason.
    :param by_size: ``{num_parts: {"episodes", "success_rate", "dead_end_rate", "invalid_rate"}}``.
    :param seconds: wall time [s].
    :param mean_act_ms: mean time of one ``act`` call [ms].
    """

    episodes: int
    success_rate: float
    dead_end_rate: float
    invalid_rate: float
    mean_steps: float
    failures: dict[str, int] = field(default_factory=dict)
    by_size: dict[int, dict[str, float]] = field(default_factory=dict)
    seconds: float = 0.0
    mean_act_ms: float = 0.0

    def summary(self) -> str:
        return (f"{self.episodes} episodes: success {self.success_rate:.3f}, dead end {self.dead_end_rate:.3f}, "
                f"invalid {self.invalid_rate:.3f}, {self.mean_steps:.2f} steps/episode")


def evaluate(policy, env, episodes: int | None = 100, *, assemblies: Iterable | None = None,
             seed: int | None = 0, progress: bool = False) -> EpisodeStats:
    """Run ``policy`` in ``env`` and measure success, dead ends and steps.

    :param policy: any object with ``act(obs, info) -> int`` (``reset(seed=...)`` is called when present).
    :param env: an ``AssemblySeq-v0`` env (wrapped or not).
    :param episodes: number of episodes from the env's own assembly source (ignored with ``assemblies``).
    :param assemblies: optional explicit assemblies, one episode each (``options={"assembly": a}``).
    :param seed: episode ``i`` resets with ``seed + i`` (None: unseeded).
    :param progress: show a tqdm progress bar of the episodes (on stderr).
    :raises agents.RobotMismatchError: when the policy was trained for another robot than the env's.
    """
    if not callable(getattr(policy, "act", None)):
        raise TypeError(f"evaluate: {type(policy).__name__} has no act(obs, info) method")
    check = getattr(policy, "check_robot", None)
    env_robot = getattr(getattr(env, "unwrapped", env), "robot", None)
    if callable(check) and env_robot is not None:
        check(env_robot)  # a learned policy knows the robot it was trained for
    items = list(assemblies) if assemblies is not None else [None] * int(episodes or 0)
    success = dead = invalid = steps = 0
    failures: Counter[str] = Counter()
    per: dict[int, Counter] = {}
    act_time, act_calls = 0.0, 0
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    for i, asm in enumerate(tqdm(items, desc="evaluate episodes", unit="episode", leave=False, disable=not progress)):
        opts = {"assembly": asm} if asm is not None else None
        obs, info = env.reset(seed=None if seed is None else seed + i, options=opts)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            try:
                reset(seed=None if seed is None else seed + i)
            except TypeError:
                reset()
        n = int(info.get("num_parts", np.asarray(obs["part_mask"]).sum()))
        done = False
        while not done:
            ta = time.perf_counter()
            a = policy.act(obs, info)
            act_time += time.perf_counter() - ta
            act_calls += 1
            obs, _, term, trunc, info = env.step(int(a))
            steps += 1
            done = term or trunc
        c = per.setdefault(n, Counter())
        c["episodes"] += 1
        if info.get("is_success"):
            success += 1
            c["success"] += 1
        else:
            reason = info.get("failure") or ("truncated" if trunc else "unknown")
            failures[reason] += 1
            if reason == "dead_end":
                dead += 1
                c["dead_end"] += 1
            else:
                invalid += 1
                c["invalid"] += 1
    k = max(len(items), 1)
    by_size = {
        n: {"episodes": c["episodes"], "success_rate": c["success"] / c["episodes"],
            "dead_end_rate": c["dead_end"] / c["episodes"], "invalid_rate": c["invalid"] / c["episodes"]}
        for n, c in sorted(per.items())
    }
    return EpisodeStats(
        episodes=len(items), success_rate=success / k, dead_end_rate=dead / k, invalid_rate=invalid / k,
        mean_steps=steps / k, failures=dict(failures), by_size=by_size, seconds=time.perf_counter() - t0,
        mean_act_ms=1000.0 * act_time / max(act_calls, 1),
    )


@dataclass
class StepErrors:
    """Step-level error counts at the planner threshold over the expert states of one size: expert actions
    (and those missed: below the threshold), valid actions leading to a dead end (and those passing the
    threshold), invalid actions (and those passing it)."""

    expert: int = 0
    missed: int = 0
    dead_end: int = 0
    dead_end_passed: int = 0
    invalid: int = 0
    invalid_passed: int = 0

    def add(self, expert: np.ndarray, dead_end: np.ndarray, invalid: np.ndarray, passed: np.ndarray) -> None:
        """Count one assembly's (states, N) boolean masks of the three kinds of action and of ``passed``."""
        self.expert += int(expert.sum())
        self.missed += int((expert & ~passed).sum())
        self.dead_end += int(dead_end.sum())
        self.dead_end_passed += int((dead_end & passed).sum())
        self.invalid += int(invalid.sum())
        self.invalid_passed += int((invalid & passed).sum())

    def rates(self) -> dict[str, float]:
        """``missed_expert_rate``, ``dead_end_pass_rate``, ``invalid_pass_rate`` (NaN without any)."""
        def rate(k: int, total: int) -> float:
            return float(k / total) if total else float("nan")
        return {"missed_expert_rate": rate(self.missed, self.expert),
                "dead_end_pass_rate": rate(self.dead_end_passed, self.dead_end),
                "invalid_pass_rate": rate(self.invalid_passed, self.invalid)}


@dataclass
class _Planners:
    """What :func:`evaluate_records` plans with (``plan``) and scores per step: the thesis's step metric of
    the network (``network``) and the error breakdown of what is followed (``followed``)."""

    config: SearchConfig
    plan: StepScorer
    followed: StepScorer
    network: StepScorer

    @property
    def threshold(self) -> float:
        return self.config.threshold if self.config.threshold is not None else self.plan.default_threshold


@dataclass
class _Tally:
    """The per-record results :func:`evaluate_records` collects, by assembly size where keyed."""

    seq_items: list[M.SequenceMetrics] = field(default_factory=list)
    step_sizes: list[np.ndarray] = field(default_factory=list)
    step_true: list[np.ndarray] = field(default_factory=list)
    step_prob: list[np.ndarray] = field(default_factory=list)
    plan_ms: dict[int, list[float]] = field(default_factory=dict)
    replays: dict[int, list[bool]] = field(default_factory=dict)
    empty: dict[int, list[bool]] = field(default_factory=dict)
    errors: dict[int, StepErrors] = field(default_factory=dict)


def evaluate_records(
    policy,
    records: Iterable,
    *,
    search: SearchConfig | None = None,
    ks: Iterable[int] = range(1, 11),
    replay: str | None = "table",
    env=None,
    step_metrics: bool = True,
    max_relevant: int = 100_000,
    progress: bool = False,
    validate: bool = False,
) -> PlanningReport:
    """Plan every feasible record with :func:`agents.plan` and compare with the expert.

    :param policy: a :class:`~agents.bc_policy.BCPolicy` (it plans with its head's scorer; the step AUC is of
        its network), or any :class:`~agents.step_scores.StepScorer` (planned with and scored).
    :param records: labelled records (``.assembly``, ``.solution``, ``.feasible``, optionally ``.table``);
        infeasible ones are skipped.
    :param search: the planner's :class:`~agents.search.SearchConfig` (default: the policy's, with every
        sequence returned, ``max_sequences=None``, the thesis's setting).
    :param ks: the k of Precision@k.
    :param replay: ``"env"`` (replay the top sequence through ``env``), ``"table"`` (through the record's
        validity table, the env's pure core) or None.
    :param env: the env for ``replay="env"`` (default: a fresh ``AssemblySeq-v0`` sized to the records).
    :param step_metrics: compute the step-by-step AUC.
    :param max_relevant: assemblies with more expert sequences than this are skipped (REL is enumerated).
    :param progress: tqdm progress bar.
    :param validate: prune the planner with each record's validity table (privileged
        :class:`~agents.step_scores.TableMask`; not the thesis's setting).
    """
    t0 = time.perf_counter()
    planners = _planners(policy, search)
    recs = [r for r in records if r.feasible]
    ks = list(ks)
    env = _replay_env(policy, env, recs) if replay == "env" else env
    it = recs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(recs, desc="evaluate", leave=False)
    tally = _Tally()
    for rec in it:
        if int(rec.solution.num_sequences) <= max_relevant:
            _evaluate_record(rec, planners, tally, ks, replay, env, step_metrics, validate)
    rep = _report(tally, step_metrics)
    rep.seconds = time.perf_counter() - t0
    return rep


def _planners(policy, search: SearchConfig | None) -> _Planners:
    """The scorers and the search configuration of :func:`evaluate_records`."""
    if not callable(getattr(policy, "scorer", None)):  # a StepScorer itself
        cfg = search if search is not None else SearchConfig(max_sequences=None)
        return _Planners(cfg, policy, policy, policy)
    cfg = search if search is not None else dataclasses.replace(policy.search, max_sequences=None)
    head = cfg.head or policy.head
    followed = policy.scorer(head, seed=None)
    network = followed if isinstance(followed, NetworkScorer) else policy.scorer("network", seed=None)
    cfg = dataclasses.replace(cfg, head=head, threshold=followed.default_threshold
                              if cfg.threshold is None else cfg.threshold)
    return _Planners(cfg, policy.scorer(head), followed, network)


def _replay_env(policy, env, recs: Sequence):
    """The env of ``replay="env"``: ``env`` checked against the policy's robot, or a fresh one."""
    if env is None:
        import gymnasium as gym

        import asp_gym  # noqa: F401

        return gym.make("AssemblySeq-v0", max_parts=max(24, max((r.num_parts for r in recs), default=7)),
                        robot=getattr(policy, "robot", None))
    if callable(getattr(policy, "check_robot", None)):
        policy.check_robot(env.unwrapped.robot)
    return env


def _evaluate_record(rec, planners: _Planners, tally: _Tally, ks: list[int], replay: str | None, env,
                     step_metrics: bool, validate: bool) -> None:
    """Plan one record, compare with the expert's sequences and add the results to ``tally``."""
    sol, a, n = rec.solution, rec.assembly, int(rec.num_parts)
    tp = time.perf_counter()
    table = getattr(rec, "table", None) or sol.table
    scorer = Pruned(planners.plan, TableMask(table)) if validate else planners.plan
    plans = plan(scorer, a, planners.config)
    tally.plan_ms.setdefault(n, []).append(1000.0 * (time.perf_counter() - tp))
    tally.seq_items.append(M.sequence_metrics(n, plans, list(sol.sequences()), ks))
    tally.empty.setdefault(n, []).append(len(plans) == 0)
    if replay is not None:
        ok = False
        if plans:
            if replay == "env":
                ok, _ = replay_sequence(env, a, plans[0].sequence)
            else:
                ok = table.is_valid_sequence(plans[0].sequence)
        tally.replays.setdefault(n, []).append(ok)
    if step_metrics:
        _step_metrics(rec, table, planners, tally)


def _step_metrics(rec, table, planners: _Planners, tally: _Tally) -> None:
    """The step-by-step probabilities over the expert states (the thesis's step metric is of the network)
    and the error breakdown of what the planner follows."""
    sol, a, n = rec.solution, rec.assembly, int(rec.num_parts)
    states = [int(s) for s in sol.expert_states()]
    probs = planners.network.for_assembly(a)(states)
    followed = probs if planners.followed is planners.network else planners.followed.for_assembly(a)(states)
    bits = np.array([[(int(sol.expert_action_mask(s)) >> i) & 1 for i in range(n)] for s in states])
    tally.step_sizes.append(np.full(probs.size, n))
    tally.step_true.append(bits.ravel())
    tally.step_prob.append(probs.ravel())
    valid = table.valid_action_masks(np.asarray(states, dtype=np.int64)).astype(np.int64)
    placed = np.array([[(s >> i) & 1 for i in range(n)] for s in states])
    expert, wrong = bits == 1, (bits == 0) & (placed == 0)
    tally.errors.setdefault(n, StepErrors()).add(expert, wrong & (valid == 1), wrong & (valid == 0),
                                                 followed >= planners.threshold)


def _report(tally: _Tally, step_metrics: bool) -> PlanningReport:
    """The :class:`PlanningReport` of the collected results (its ``seconds`` is the caller's)."""
    agg = M.aggregate_by_size(tally.seq_items)
    rep = PlanningReport()
    step_per: dict[int, float] = {}
    if step_metrics and tally.step_sizes:
        step_per, rep.step_auc_macro = M.step_pr_auc_by_size(
            np.concatenate(tally.step_sizes), np.concatenate(tally.step_true), np.concatenate(tally.step_prob))
    for n, sr in agg.items():
        times = np.array(tally.plan_ms.get(n, [np.nan]))
        replays = tally.replays
        rep.by_size[n] = {
            "num_assemblies": sr.num_assemblies,
            "seq_auc": sr.seq_auc,
            "seq_auc_pooled": sr.seq_auc_pooled,
            "step_auc": step_per.get(n, float("nan")),
            "p_at_k": sr.p_at_k,
            "p_at_k_count": sr.p_at_k_count,
            "top1_hit_rate": sr.top1_hit_rate,
            "replay_success": float(np.mean(replays[n])) if n in replays else None,
            "plan_ms_median": float(np.median(times)),
            "plan_ms_p90": float(np.percentile(times, 90)),
            "mean_retrieved": sr.mean_retrieved,
            "mean_relevant": sr.mean_relevant,
            "no_sequence_rate": float(np.mean(tally.empty.get(n, [0]))),
        }
        if n in tally.errors:
            rep.by_size[n].update(tally.errors[n].rates())
        rep.curves[n] = sr.curve
    if agg:
        rep.seq_auc_macro = float(np.mean([v["seq_auc"] for v in rep.by_size.values()]))
    if tally.replays:
        rep.replay_success = float(np.mean([x for v in tally.replays.values() for x in v]))
    return rep
