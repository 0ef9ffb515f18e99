"""agents: learned assembly sequence planning on top of ``asp_gym`` and ``experts``.

Behaviour cloning of the exact expert with the thesis's Graph Assembly Network (a heterogeneous GNN over
the assembly graph), a learned validity model (not in the thesis), the Algorithm-1 sequence search over
any step scorer, feasibility scorers, RL baselines and the thesis's metrics::

    import experts, agents

    data = experts.load_dataset("runs/data/default20k")
    train, test = data.feasible_only().split((0.9, 0.1), seed=0)
    policy = agents.train_bc(train)                      # the best measured planner
    plans = policy.plan(test[0].assembly)                # ranked: plans[0].sequence, plans[0].score
    policy.save("runs/bc.pt"); policy = agents.BCPolicy.load("runs/bc.pt")
    thesis = agents.train_bc(train, network="thesis", validity=False)   # the thesis's reproduction
    agents.plan(agents.NetworkScorer(thesis.model), test[0].assembly, agents.SearchConfig(threshold=0.3))

The user API (``agents.__all__``; everything else is importable from its module):

* imitation learning -- :func:`train_bc` (with :class:`TrainConfig`, :class:`NetworkConfig` /
  :func:`network_config`, :class:`ValidityModelConfig`) returns a :class:`BCPolicy` (acting, planning,
  saving, loading);
* planning -- :func:`plan` runs Algorithm 1 (:class:`SearchConfig`) over any :class:`StepScorer`, the step
  probabilities of one assembly: :class:`NetworkScorer`, :class:`ValidityScorer`, :class:`MinScorer`,
  :class:`Pruned`, :class:`PolicyScorer` and the PRIVILEGED :class:`TableMask` (the simulator's own
  validity table); a :class:`BCPolicy`'s named heads (``SearchConfig.head``) are the registry
  :data:`agents.step_scores.HEAD_REGISTRY`. :class:`SearchAgent` acts with a search ordered by any
  policy's probabilities;
* evaluation -- :func:`evaluate` (any :class:`Policy`, e.g. the baselines :class:`RandomPolicy`,
  :class:`MaskedRandomPolicy`, in ``AssemblySeq-v0``) and :func:`evaluate_records` (planners against the
  expert, the thesis's metrics);
* benchmark -- :func:`benchmark` (:class:`BenchmarkConfig`) scores any policy on a suite's splits:
  greedy, model-only search, oracle search (privileged) and a masked-random control (:class:`BenchmarkResult`);
* feasibility -- :func:`fit_feasibility` (:class:`FeasibilityConfig`) returns a :class:`FeasibilityScorer`;
* reinforcement learning -- :func:`train_rl` (:class:`RLConfig`) returns an :class:`RLPolicy`;
* errors -- :class:`RobotMismatchError` (a policy used with another robot than its own).

Internals by module: :mod:`agents.samples` (imitation samples) -> :mod:`agents.graph_data` (graphs,
dense batches, ``collate``; node inputs from :mod:`agents.features`) -> :mod:`agents.model` (the network)
-> :mod:`agents.train` (``bc_loss``) -> :mod:`agents.step_scores` / :mod:`agents.search` (the engine
``search_sequences``) -> :mod:`agents.bc_policy` -> :mod:`agents.evaluation` and :mod:`agents.metrics`;
:mod:`agents.validity_model`, :mod:`agents.checkpoint`, :mod:`agents.feasibility`, :mod:`agents.rl`
(``evaluate_rl``, ``dense_batch_from_obs``), :mod:`agents.demo`.

The names load on first use (``import agents`` imports no PyTorch), so the ``asp-gym`` command starts its
Ctrl-C handling before the heavy modules load (:mod:`agents.cli`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from agents._lazy import lazy_exports

if TYPE_CHECKING:  # the static view of the lazy names below
    from agents.bc_policy import BCPolicy, RobotMismatchError
    from agents.benchmark_config import BenchmarkConfig
    from agents.benchmark_result import BenchmarkResult
    from agents.benchmark_runner import benchmark
    from agents.evaluation import evaluate, evaluate_records
    from agents.feasibility import FeasibilityConfig, FeasibilityScorer, fit_feasibility
    from agents.model_config import NetworkConfig, network_config
    from agents.policies import MaskedRandomPolicy, Policy, RandomPolicy
    from agents.rl import RLConfig, RLPolicy, train_rl
    from agents.search import SearchConfig, plan
    from agents.search_agent import SearchAgent
    from agents.step_scores import (
        MinScorer,
        NetworkScorer,
        PolicyScorer,
        Pruned,
        StepScorer,
        TableMask,
        ValidityScorer,
    )
    from agents.train import train_bc
    from agents.train_config import TrainConfig
    from agents.validity_model import ValidityModelConfig
    from agents.validity_model3d import ValidityModel3DConfig

__all__ = [
    # imitation learning
    "train_bc",
    "TrainConfig",
    "NetworkConfig",
    "network_config",
    "ValidityModelConfig",
    "ValidityModel3DConfig",
    "BCPolicy",
    # planning
    "plan",
    "SearchConfig",
    "StepScorer",
    "NetworkScorer",
    "ValidityScorer",
    "MinScorer",
    "TableMask",
    "Pruned",
    "PolicyScorer",
    "SearchAgent",
    # evaluation
    "Policy",
    "RandomPolicy",
    "MaskedRandomPolicy",
    "evaluate",
    "evaluate_records",
    # benchmark
    "benchmark",
    "BenchmarkConfig",
    "BenchmarkResult",
    # feasibility
    "fit_feasibility",
    "FeasibilityConfig",
    "FeasibilityScorer",
    # reinforcement learning
    "train_rl",
    "RLPolicy",
    "RLConfig",
    # errors
    "RobotMismatchError",
]

# name -> module that defines it; the module is imported on first use (agents/_lazy.py)
_EXPORTS = {
    "train_bc": "agents.train",
    "TrainConfig": "agents.train_config",
    "NetworkConfig": "agents.model_config",
    "network_config": "agents.model_config",
    "ValidityModelConfig": "agents.validity_model",
    "ValidityModel3DConfig": "agents.validity_model3d",
    "BCPolicy": "agents.bc_policy",
    "plan": "agents.search",
    "SearchConfig": "agents.search",
    "StepScorer": "agents.step_scores",
    "NetworkScorer": "agents.step_scores",
    "ValidityScorer": "agents.step_scores",
    "MinScorer": "agents.step_scores",
    "TableMask": "agents.step_scores",
    "Pruned": "agents.step_scores",
    "PolicyScorer": "agents.step_scores",
    "SearchAgent": "agents.search_agent",
    "Policy": "agents.policies",
    "RandomPolicy": "agents.policies",
    "MaskedRandomPolicy": "agents.policies",
    "evaluate": "agents.evaluation",
    "evaluate_records": "agents.evaluation",
    "benchmark": "agents.benchmark_runner",
    "BenchmarkConfig": "agents.benchmark_config",
    "BenchmarkResult": "agents.benchmark_result",
    "fit_feasibility": "agents.feasibility",
    "FeasibilityConfig": "agents.feasibility",
    "FeasibilityScorer": "agents.feasibility",
    "train_rl": "agents.rl",
    "RLPolicy": "agents.rl",
    "RLConfig": "agents.rl",
    "RobotMismatchError": "agents.bc_policy",
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals(), submodules=True)
