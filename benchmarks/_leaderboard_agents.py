"""The agents of :mod:`benchmarks.leaderboard`: what each row is, what it is given, and how it is trained.

* ``expert``: :class:`ExpertPlan`, the exhaustive expert's plan of each assembly (its records' solution):
  the upper bound, PRIVILEGED (it knows the validity table);
* ``masked-random``: :class:`agents.MaskedRandomPolicy`, uniform among the env's valid actions (PRIVILEGED:
  the env's action mask); its job also runs the masked-random + oracle search control;
* ``bc-thesis``, ``bc-relational``, ``bc-relational-validity``: :func:`agents.train_bc` on a labelled subset
  of ``train``, early stopping on a subset of ``val``; they act without the env's mask;
* ``maskable-ppo-graph``, ``ppo-graph``, ``dqn-graph``: :func:`agents.train_rl` with the graph extractor on
  feasible ``train`` assemblies; the checkpoint with the best greedy success on a subset of ``val`` is kept
  (:class:`ValSnapshots`). MaskablePPO acts among the env's mask (PRIVILEGED input, as in its training).

Each trained agent is a trainer ``f(train_records, val_records, seed=...)`` for :func:`agents.benchmark`.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["AgentSpec", "AGENTS", "TRAINED", "ExpertPlan", "ValSnapshots", "trainer", "spec_of", "bc_records"]


@dataclass(frozen=True)
class AgentSpec:
    """One row of the leaderboard.

    :param name: the row's name (and job name prefix).
    :param kind: ``"expert"``, ``"masked-random"``, ``"bc"`` or ``"rl"``.
    :param option: the network variant (BC) or the algorithm (RL).
    :param validity: BC: fit the learned validity model (as the default ``train_bc`` does; here with the
        budgets the committed rows were measured with, :meth:`agents.TrainConfig.thesis` and
        :meth:`agents.ValidityModelConfig.long_fit`).
    :param env_mask: the agent acts among the env's action mask (PRIVILEGED input).
    :param inputs: what the model reads, in words.
    """

    name: str
    kind: str
    option: str = ""
    validity: bool = False
    env_mask: bool = False
    inputs: str = ""


_GRAPH = "the assembly graph (part poses, surface relations and contacts in the base frame)"
AGENTS = (
    AgentSpec("expert", "expert", env_mask=True,
              inputs="PRIVILEGED: the exhaustive expert's solution of the env's validity table"),
    AgentSpec("masked-random", "masked-random", env_mask=True,
              inputs="PRIVILEGED: the env's action mask (uniform among the valid actions); nothing learned"),
    AgentSpec("bc-thesis", "bc", "thesis",
              inputs=f"{_GRAPH}, thesis inputs; no grasp set, no support rule, no env mask"),
    AgentSpec("bc-relational", "bc", "relational",
              inputs=f"{_GRAPH}; no grasp set, no support rule, no env mask"),
    AgentSpec("bc-relational-validity", "bc", "relational", validity=True,
              inputs=f"{_GRAPH}; its learned validity model is given the gripper's grasp set and computes the "
                     "support rule (contact, profiles first) exactly from the geometry; no env mask"),
    AgentSpec("maskable-ppo-graph", "rl", "maskable_ppo", env_mask=True,
              inputs=f"{_GRAPH} (compact relational trunk); PRIVILEGED: acts among the env's action mask"),
    AgentSpec("ppo-graph", "rl", "ppo", inputs=f"{_GRAPH} (compact relational trunk); no env mask"),
    AgentSpec("dqn-graph", "rl", "dqn", inputs=f"{_GRAPH} (compact relational trunk); no env mask"),
)
"""Every row, in the leaderboard's order."""
TRAINED = tuple(a.name for a in AGENTS if a.kind in ("bc", "rl"))
"""The rows trained once per training seed."""


class ExpertPlan:
    """PRIVILEGED: the exhaustive expert acting on the records' own solutions: in each state the lowest
    expert action (a part from which the assembly can still be completed); with none (an infeasible
    assembly), the lowest valid action of ``info["action_mask"]``, else part 0.

    :param records: the records of the episodes (their ``assembly`` and ``solution``).
    """

    name = "expert"

    def __init__(self, records: Sequence) -> None:
        self._solutions = {r.assembly: r.solution for r in records}

    def act(self, obs: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        from agents.graph_data import state_of_obs
        from asp_gym.core import parts_from_state

        sol = self._solutions[info["assembly"]]
        choices = parts_from_state(sol.expert_action_mask(state_of_obs(obs)))
        if choices:
            return int(choices[0])
        valid = [i for i, v in enumerate(info.get("action_mask", ())) if v]
        return int(valid[0]) if valid else 0


class ValSnapshots(BaseCallback):
    """An SB3 callback that keeps a copy of the policy's weights at each point of the held-out learning
    curve (the schedule of :class:`agents.rl.tracker.Tracker`: the start, then every ``every`` env steps),
    so that the point with the best validation success can be restored after training (:meth:`restore`).

    :param every: the env steps between evaluations (``RLConfig.eval_every``).
    """

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every, self.next = int(every), 0
        self.states: dict[int, dict] = {}

    def _take(self) -> None:
        self.states[int(self.num_timesteps)] = copy.deepcopy(self.model.policy.state_dict())

    def _on_training_start(self) -> None:
        self._take()
        self.next = self.every

    def _on_step(self) -> bool:
        if self.every and self.num_timesteps >= self.next:
            self._take()
            while self.next <= self.num_timesteps:
                self.next += self.every
        return True

    def restore(self, policy, curve: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """Load into ``policy`` the weights of the curve point with the best validation success (the later
        one on a tie; the final weights when that point has no snapshot); what was selected."""
        best = max(curve, key=lambda p: (p["success_rate"], p["timesteps"]))
        steps, last = int(best["timesteps"]), int(curve[-1]["timesteps"])
        restored = steps != last and steps in self.states
        if restored:
            policy.model.policy.load_state_dict(self.states[steps])
            policy.model.policy.set_training_mode(False)
        chosen = steps if restored else last
        return {"selected_timesteps": chosen, "restored": restored,
                "val_success": float(next(p["success_rate"] for p in curve if p["timesteps"] == chosen))}


def bc_records(records, n: int):
    """The first ``n`` records of a split (feasible and infeasible; BC learns from the feasible ones)."""
    return records[: min(n, len(records))]


def _bc(spec: AgentSpec, args) -> Callable:
    def train(train_records, val_records, seed: int = 0):
        import agents

        tr, va = bc_records(train_records, args.bc_train), bc_records(val_records, args.bc_val)
        validity = agents.ValidityModelConfig.long_fit() if spec.validity else False  # the measured budgets
        if validity and args.validity_min_steps is not None:  # smoke tests only
            validity = agents.ValidityModelConfig.long_fit(min_steps=args.validity_min_steps)
        t0 = time.perf_counter()
        pol = agents.train_bc(tr, network=spec.option, validity=validity, val_dataset=va, seed=seed,
                              train=agents.TrainConfig.thesis(), epochs=args.bc_epochs, patience=args.bc_patience, num_threads=args.threads,
                              progress=args.progress)
        info = pol.train_info
        greedy = agents.BCPolicy(pol.model, validity=pol.validity, search=pol.search, mode="greedy",
                                 robot=pol.robot, train_info=info)
        greedy.leaderboard_training = {
            "train_records": len(tr), "val_records": len(va), "demonstrations": sum(r.feasible for r in tr),
            "train_states": info.get("num_train_samples"), "epochs_run": len(info.get("history", []) or []),
            "best_epoch": info.get("best_epoch"), "seconds": time.perf_counter() - t0,
            "head": pol.head, "threshold": pol.threshold, "parameters": pol.model.num_parameters()}
        return greedy

    return train


def _rl(spec: AgentSpec, args) -> Callable:
    def train(train_records, val_records, seed: int = 0):
        import agents

        pool = train_records.feasible_only()[: args.rl_pool]
        val = val_records[: args.rl_val]
        snaps = ValSnapshots(args.rl_eval_every)
        cfg = agents.RLConfig(total_timesteps=args.rl_steps, seed=seed, extractor="graph",
                              eval_every=args.rl_eval_every, eval_episodes=None, progress=args.progress,
                              num_threads=args.threads, n_envs=args.rl_envs)
        pol = agents.train_rl(spec.option, pool, eval_assemblies=val, config=cfg, callback=snaps)
        info = pol.train_info
        chosen = snaps.restore(pol, info["curve"])
        pol.leaderboard_training = {
            "train_assemblies": len(pool), "val_records": len(val), "env_steps": info["timesteps"],
            "seconds": info["train_seconds"], "steps_per_s": info["steps_per_s"],
            "val_curve": [{k: p[k] for k in ("timesteps", "success_rate", "dead_end_rate", "invalid_rate")}
                          for p in info["curve"]], **chosen}
        return pol

    return train


def trainer(name: str, args) -> Callable:
    """The trainer ``f(train, val, seed=...)`` of the trained row ``name`` (one of :data:`TRAINED`)."""
    spec = next(a for a in AGENTS if a.name == name)
    return _bc(spec, args) if spec.kind == "bc" else _rl(spec, args)


def spec_of(name: str) -> AgentSpec:
    """The :class:`AgentSpec` of a row's name."""
    return next(a for a in AGENTS if a.name == name)
