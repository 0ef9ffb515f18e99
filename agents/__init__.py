"""agents: learned assembly sequence planning on top of ``asp_gym`` and ``experts``.

The Graph Assembly Network of the thesis (a heterogeneous GNN over the assembly graph), behaviour
cloning of the exact expert, the Algorithm-1 sequence planner, a policy protocol with ``evaluate``, and
the thesis's metrics::

    import experts, agents

    data = experts.load_dataset("runs/data/ds5k")
    train, test = data.feasible_only().split((0.9, 0.1), seed=0)
    policy = agents.train_bc(train, epochs=33, seed=0)
    plans = policy.plan(test[0].assembly)          # ranked: plans[0].sequence, plans[0].score
    policy.save("runs/bc.pt"); policy = agents.BCPolicy.load("runs/bc.pt")

Not in the thesis: ``agents.train_bc(train, validity=True)`` also fits a :class:`ValidityModel` (the
robot's reachability and pairwise collision facts predicted from the part poses, composed exactly for
every state); the policy then plans model-only with it (``head="valid"``; ``"min"`` also uses the network).
"""

from agents import metrics
from agents.checkpoint import load_checkpoint, save_checkpoint
from agents.evaluation import EvaluationReport, evaluate_records
from agents.graph_data import (
    AssemblyTensors,
    DenseBatch,
    FeatureConfig,
    StateDataset,
    assembly_to_heterodata,
    build_samples,
    collate,
    obs_to_heterodata,
    sinusoidal_encoding,
)
from agents.model import GANConfig, GraphAssemblyNetwork, pooled_latent
from agents.planner import BCPolicy, PlannedSequence, PlanResult, search_sequences
from agents.policies import EvalResult, MaskedRandomPolicy, Policy, RandomPolicy, evaluate
from agents.train import TrainConfig, bc_loss, train_bc
from agents.validity_model import ValidityModel, ValidityModelConfig, fit_validity_model

__all__ = [
    "GraphAssemblyNetwork",
    "GANConfig",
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
    "PlannedSequence",
    "PlanResult",
    "search_sequences",
    "Policy",
    "RandomPolicy",
    "MaskedRandomPolicy",
    "EvalResult",
    "evaluate",
    "evaluate_records",
    "EvaluationReport",
    "save_checkpoint",
    "load_checkpoint",
    "metrics",
    "ValidityModel",
    "ValidityModelConfig",
    "fit_validity_model",
]
