"""agents: learned assembly sequence planning on top of ``asp_gym`` and ``experts``.

Behaviour cloning of the exact expert with the thesis's Graph Assembly Network (a heterogeneous GNN over
the assembly graph), a learned validity model (not in the thesis), the Algorithm-1 sequence search, a
policy protocol with ``evaluate``, and the thesis's metrics::

    import experts, agents

    data = experts.load_dataset("runs/data/default20k")
    train, test = data.feasible_only().split((0.9, 0.1), seed=0)
    policy = agents.train_bc(train)                      # the best measured planner
    plans = policy.plan(test[0].assembly)                # ranked: plans[0].sequence, plans[0].score
    policy.save("runs/bc.pt"); policy = agents.BCPolicy.load("runs/bc.pt")
    thesis = agents.train_bc(train, network="thesis", validity=False)   # the thesis's reproduction

Data flow: records -> :mod:`agents.samples` (imitation samples) -> :mod:`agents.graph_data` (graphs,
dense batches; node inputs from :mod:`agents.features`) -> :mod:`agents.model` (the network) ->
:mod:`agents.train` -> :mod:`agents.bc_policy` (planning with :mod:`agents.search`, optionally with
:mod:`agents.validity_model`) -> :mod:`agents.evaluation` (env episodes and the thesis's metrics of
:mod:`agents.metrics`). Configuration is dataclasses: :class:`NetworkConfig`, :class:`FeatureConfig`,
:class:`TrainConfig`, :class:`ValidityModelConfig`, :class:`SearchConfig`, :class:`DemoConfig`.

The names load on first use (``import agents`` imports no PyTorch), so the ``asp-gym`` command starts its
Ctrl-C handling before the heavy modules load (:mod:`agents.cli`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the static view of the lazy names below
    from agents import metrics  # noqa: F401
    from agents.bc_policy import BCPolicy, RobotMismatchError
    from agents.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
    from agents.demo import DemoConfig, run_demo
    from agents.evaluation import EpisodeStats, PlanningReport, evaluate, evaluate_records, replay_sequence
    from agents.feasibility import FeasibilityConfig, FeasibilityScorer, FlowConfig, fit_feasibility
    from agents.features import FeatureConfig, sinusoidal_encoding
    from agents.graph_data import (
        AssemblyTensors,
        DenseBatch,
        assembly_to_heterodata,
        collate,
        obs_to_heterodata,
    )
    from agents.model import VARIANTS, GraphAssemblyNetwork, NetworkConfig, network_config, pooled_latent
    from agents.policies import MaskedRandomPolicy, Policy, RandomPolicy
    from agents.rl import RLConfig, RLPolicy, SearchAgent, evaluate_rl, train_rl
    from agents.samples import StateDataset, build_samples
    from agents.search import (
        DEFAULT_THRESHOLDS,
        HEADS,
        PlannedSequence,
        PlanResult,
        SearchConfig,
        search_sequences,
    )
    from agents.train import TrainConfig, bc_loss, train_bc
    from agents.validity_model import ValidityModel, ValidityModelConfig, fit_validity_model

__all__ = [
    "GraphAssemblyNetwork",
    "NetworkConfig",
    "network_config",
    "VARIANTS",
    "pooled_latent",
    "FeatureConfig",
    "sinusoidal_encoding",
    "AssemblyTensors",
    "assembly_to_heterodata",
    "obs_to_heterodata",
    "DenseBatch",
    "collate",
    "StateDataset",
    "build_samples",
    "TrainConfig",
    "train_bc",
    "bc_loss",
    "BCPolicy",
    "RobotMismatchError",
    "SearchConfig",
    "HEADS",
    "DEFAULT_THRESHOLDS",
    "PlannedSequence",
    "PlanResult",
    "search_sequences",
    "Policy",
    "RandomPolicy",
    "MaskedRandomPolicy",
    "EpisodeStats",
    "evaluate",
    "PlanningReport",
    "evaluate_records",
    "replay_sequence",
    "save_checkpoint",
    "load_checkpoint",
    "CheckpointError",
    "metrics",
    "ValidityModel",
    "ValidityModelConfig",
    "fit_validity_model",
    "FeasibilityConfig",
    "FlowConfig",
    "FeasibilityScorer",
    "fit_feasibility",
    "DemoConfig",
    "run_demo",
    "RLConfig",
    "RLPolicy",
    "train_rl",
    "evaluate_rl",
    "SearchAgent",
]

# name -> module that defines it; :func:`__getattr__` imports the module on first use
_EXPORTS = {
    "metrics": "agents.metrics",
    "BCPolicy": "agents.bc_policy",
    "RobotMismatchError": "agents.bc_policy",
    "CheckpointError": "agents.checkpoint",
    "load_checkpoint": "agents.checkpoint",
    "save_checkpoint": "agents.checkpoint",
    "DemoConfig": "agents.demo",
    "run_demo": "agents.demo",
    "EpisodeStats": "agents.evaluation",
    "PlanningReport": "agents.evaluation",
    "evaluate": "agents.evaluation",
    "evaluate_records": "agents.evaluation",
    "replay_sequence": "agents.evaluation",
    "FeasibilityConfig": "agents.feasibility",
    "FeasibilityScorer": "agents.feasibility",
    "FlowConfig": "agents.feasibility",
    "fit_feasibility": "agents.feasibility",
    "FeatureConfig": "agents.features",
    "sinusoidal_encoding": "agents.features",
    "AssemblyTensors": "agents.graph_data",
    "DenseBatch": "agents.graph_data",
    "assembly_to_heterodata": "agents.graph_data",
    "collate": "agents.graph_data",
    "obs_to_heterodata": "agents.graph_data",
    "VARIANTS": "agents.model",
    "GraphAssemblyNetwork": "agents.model",
    "NetworkConfig": "agents.model",
    "network_config": "agents.model",
    "pooled_latent": "agents.model",
    "MaskedRandomPolicy": "agents.policies",
    "Policy": "agents.policies",
    "RandomPolicy": "agents.policies",
    "RLConfig": "agents.rl",
    "RLPolicy": "agents.rl",
    "SearchAgent": "agents.rl",
    "evaluate_rl": "agents.rl",
    "train_rl": "agents.rl",
    "StateDataset": "agents.samples",
    "build_samples": "agents.samples",
    "DEFAULT_THRESHOLDS": "agents.search",
    "HEADS": "agents.search",
    "PlannedSequence": "agents.search",
    "PlanResult": "agents.search",
    "SearchConfig": "agents.search",
    "search_sequences": "agents.search",
    "TrainConfig": "agents.train",
    "bc_loss": "agents.train",
    "train_bc": "agents.train",
    "ValidityModel": "agents.validity_model",
    "ValidityModelConfig": "agents.validity_model",
    "fit_validity_model": "agents.validity_model",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    loaded = importlib.import_module(module)
    value = loaded if module == f"agents.{name}" else getattr(loaded, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
