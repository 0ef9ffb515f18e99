"""Feasibility prediction (thesis Sec. 4.5 and 5.4): how likely an assembly is to be completable by the
robot, learned from feasible assemblies only (the binary set-size baseline excepted)::

    import experts, agents

    data = experts.load_dataset("runs/data/default20k")
    scorer = agents.fit_feasibility(data)                 # the best measured: the learned validity model
    scorer3d = agents.fit_feasibility(frames3d_data)      # frames3d: the 3D learned validity model
    scorer(assembly), scorer.threshold, scorer.predict(assembly)
    flow = agents.fit_feasibility(data, "flow", vectors="latent", network="thesis")   # the thesis's flow
    fit, held = agents.feasibility.hold_out(data)       # a policy of your own: train it on fit only
    scorer = agents.fit_feasibility(fit, policy=my_policy, val_records=held)   # threshold from held
    scorer.save("runs/feasibility.pt"); scorer = agents.FeasibilityScorer.load("runs/feasibility.pt")

Modules: :mod:`~agents.feasibility.config` (the options), :mod:`~agents.feasibility.inputs` (what a scorer
reads of an assembly), :mod:`~agents.feasibility.best_sequence` (the best sequence score, exact or under a
search budget), :mod:`~agents.feasibility.flow` (the RealNVP flow), :mod:`~agents.feasibility.ocsvm`
(the one-class SVM), :mod:`~agents.feasibility.thresholds`, :mod:`~agents.feasibility.scorer` (the fitted
scorer and its checkpoint), :mod:`~agents.feasibility.fit` (:func:`fit_feasibility`).
"""

from agents.feasibility.best_sequence import BestSequence, best_sequence, exact_best_sequence
from agents.feasibility.config import (
    METHODS,
    THRESHOLD_RULES,
    VECTOR_KINDS,
    FeasibilityConfig,
    FlowConfig,
    OCSVMConfig,
    SetSizeConfig,
)
from agents.feasibility.fit import LEVEL_DEFAULTS, default_config, fit_feasibility, hold_out
from agents.feasibility.flow import DensityFlow, fit_flow
from agents.feasibility.inputs import (
    assembly_vectors,
    best_sequence_score,
    best_validity_sequence,
    latent_vectors,
    validity_summary,
)
from agents.feasibility.ocsvm import OneClassModel, fit_ocsvm
from agents.feasibility.scorer import FeasibilityScorer
from agents.feasibility.thresholds import balanced_threshold, quantile_threshold, rates

__all__ = [
    "METHODS",
    "VECTOR_KINDS",
    "THRESHOLD_RULES",
    "FeasibilityConfig",
    "FlowConfig",
    "OCSVMConfig",
    "SetSizeConfig",
    "fit_feasibility",
    "default_config",
    "hold_out",
    "LEVEL_DEFAULTS",
    "FeasibilityScorer",
    "DensityFlow",
    "fit_flow",
    "OneClassModel",
    "fit_ocsvm",
    "assembly_vectors",
    "latent_vectors",
    "validity_summary",
    "best_sequence_score",
    "best_validity_sequence",
    "BestSequence",
    "best_sequence",
    "exact_best_sequence",
    "quantile_threshold",
    "balanced_threshold",
    "rates",
]
