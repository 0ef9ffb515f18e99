"""Field checks of the agents' configuration dataclasses (issue 19, item 10; issue 18, the range checks
written once): bools, floats for ints, strings, NaN and infinities are refused in one line naming
``Class.field`` -- before, each of these values was accepted (or coerced) silently."""

from __future__ import annotations

import math

import pytest

from agents import cli
from agents.feasibility.config import FeasibilityConfig, FlowConfig, OCSVMConfig, SetSizeConfig
from agents.features import FeatureConfig
from agents.model import NetworkConfig
from agents.search import SearchConfig
from agents.train import TrainConfig
from agents.validity_model import ValidityModelConfig

NAN, INF = math.nan, math.inf

CASES = [
    (SearchConfig, "time_budget_s", NAN, r"SearchConfig.time_budget_s=nan: must be a finite number > 0 \(or None\)"),
    (SearchConfig, "threshold", NAN, r"SearchConfig.threshold=nan: must be a finite number in \[0, 1\]"),
    (SearchConfig, "max_states", 0, r"SearchConfig.max_states=0: must be an integer >= 1"),
    (SearchConfig, "batch_states", 1.5, r"SearchConfig.batch_states=1.5: must be an integer >= 1"),
    (SearchConfig, "max_sequences", True, r"SearchConfig.max_sequences=True: must be an integer"),
    (SearchConfig, "fallback_thresholds", (NAN,), r"SearchConfig.fallback_thresholds=nan"),
    (TrainConfig, "lr", NAN, r"TrainConfig.lr=nan: must be a finite number > 0"),
    (TrainConfig, "epochs", 2.5, r"TrainConfig.epochs=2.5: must be an integer >= 1"),
    (TrainConfig, "reg_weight", INF, r"TrainConfig.reg_weight=inf: must be a finite number"),
    (TrainConfig, "seed", "0", r"TrainConfig.seed='0': must be an integer >= 0"),
    (NetworkConfig, "hidden_channels", 8.5, r"NetworkConfig.hidden_channels=8.5: must be an integer >= 1"),
    (NetworkConfig, "dropout", NAN, r"NetworkConfig.dropout=nan: must be a finite number in \[0, 1\]"),
    (NetworkConfig, "pair_channels", 0, r"NetworkConfig.pair_channels=0: must be an integer >= 1"),
    (NetworkConfig, "norm_affine", "yes", r"NetworkConfig.norm_affine='yes': must be True or False"),
    (FeatureConfig, "pe_dim", 16.0, r"FeatureConfig.pe_dim=16.0: must be an integer >= 0"),
    (FeatureConfig, "workspace", 1, r"FeatureConfig.workspace=1: must be True or False"),
    (ValidityModelConfig, "hidden", 8.5, r"ValidityModelConfig.hidden=8.5: must be an integer >= 1"),
    (ValidityModelConfig, "lr", NAN, r"ValidityModelConfig.lr=nan: must be a finite number > 0"),
    (ValidityModelConfig, "max_opening_mm", INF, r"ValidityModelConfig.max_opening_mm=inf"),
    (FlowConfig, "weight_decay", NAN, r"FlowConfig.weight_decay=nan: must be a finite number >= 0"),
    (FlowConfig, "noise_std", INF, r"FlowConfig.noise_std=inf: must be a finite number >= 0"),
    (FeasibilityConfig, "keep_rate", "0.9", r"FeasibilityConfig.keep_rate='0.9': must be a finite number in \(0, 1\)"),
    (FeasibilityConfig, "num_threads", 1.5, r"FeasibilityConfig.num_threads=1.5: must be an integer >= 1 \(or None\)"),
    (FeasibilityConfig, "flow", "small", r"FeasibilityConfig.flow='small': must be a FlowConfig"),
    (FeasibilityConfig, "ocsvm", 0.1, r"FeasibilityConfig.ocsvm=0.1: must be a OCSVMConfig"),
    (OCSVMConfig, "nu", NAN, r"OCSVMConfig.nu=nan: must be a finite number in \(0, 1\]"),
    (SetSizeConfig, "binary", 1, r"SetSizeConfig.binary=1: must be True or False"),
]


@pytest.mark.parametrize(("cls", "field", "value", "match"), CASES,
                         ids=[f"{c.__name__}.{f}={v!r}" for c, f, v, _ in CASES])
def test_config_field_refused_in_one_line(cls, field, value, match):
    with pytest.raises(ValueError, match=match) as info:
        cls(**{field: value})
    assert "\n" not in str(info.value)


def test_defaults_and_the_thesis_values_pass():
    for cls in (SearchConfig, TrainConfig, NetworkConfig, FeatureConfig, ValidityModelConfig, FlowConfig,
                OCSVMConfig, SetSizeConfig, FeasibilityConfig):
        cls()
    FlowConfig(num_layers=749, hidden=94)  # the thesis's flow
    SearchConfig(threshold=1, time_budget_s=2)  # ints are numbers


@pytest.mark.parametrize("command", ["plan", "evaluate"])
def test_plan_and_evaluate_refuse_a_nan_time_budget_before_loading(tmp_path, capsys, command):
    argv = [command, str(tmp_path / "missing.pt")] + ([str(tmp_path / "a.json")] if command == "plan" else [])
    assert cli.main([*argv, "--time-budget-s", "nan"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "SearchConfig.time_budget_s=nan: must be a finite number > 0" in err, err


def test_feasibility_fit_refuses_a_huge_flow_before_any_work(tmp_path, capsys):
    # before: the validity model was fitted first, then building the flow failed as an internal error
    argv = ["feasibility", "fit", str(tmp_path / "no-dataset"), "--out", str(tmp_path / "s.pt"), "--method",
            "flow", "--flow-hidden", "100000000"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "FlowConfig(num_layers=6, hidden=100000000, blocks=2)" in err, err
    assert "above the size guard" in err
