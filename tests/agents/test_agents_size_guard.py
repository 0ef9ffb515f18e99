"""The size guard (issue 19, item 2): every network, validity model and flow is measured from its config
before anything is built, with exact counts; a checkpoint whose config asks for a huge model is refused
as a CheckpointError at once, never built until memory runs out."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import BCPolicy, network_config
from agents.checkpoint import CheckpointError
from agents.feasibility.config import FeasibilityConfig, FlowConfig
from agents.feasibility.flow import DensityFlow
from agents.feasibility.scorer import FeasibilityScorer
from agents.features import FeatureConfig
from agents.model import GraphAssemblyNetwork, NetworkConfig
from agents.size_guard import (
    MAX_PARAMETERS,
    ModelSizeError,
    flow_size,
    network_size,
)
from agents.validity_model import ValidityModel, ValidityModelConfig, validity_model_size

HUGE_VALIDITY = {"hidden": 16384, "layers": 64}


def _linears(module: torch.nn.Module) -> int:
    return sum(isinstance(m, torch.nn.Linear) for m in module.modules())


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(c=st.integers(1, 24), blocks=st.integers(1, 3), parts=st.integers(1, 2), heads=st.integers(1, 3),
       relation=st.integers(0, 2), rheads=st.integers(1, 4), pair=st.integers(1, 9), norm=st.sampled_from(
           ("instance", "layer", "none")), affine=st.booleans(), state=st.integers(0, 3), workspace=st.booleans(),
       contact=st.booleans(), pe=st.sampled_from((0, 2, 16)))
def test_network_size_is_the_built_networks_parameter_count(c, blocks, parts, heads, relation, rheads, pair, norm,
                                                           affine, state, workspace, contact, pe):
    cfg = NetworkConfig(hidden_channels=c, surface_blocks=blocks, part_blocks=parts, heads=heads,
                        relation_layers=relation, relation_heads=min(rheads, c), pair_channels=pair, norm=norm,
                        norm_affine=affine, state_blocks=min(state, blocks),
                        features=FeatureConfig(pe_dim=pe, workspace=workspace, contact=contact))
    assert network_size(cfg)[0] == GraphAssemblyNetwork(cfg).num_parameters()


def test_named_networks_have_their_documented_sizes():
    assert network_size(network_config("thesis"))[0] == 51_701
    assert network_size(network_config("relational"))[0] == 203_309


@pytest.mark.parametrize(("hidden", "layers"), [(128, 3), (7, 1), (5, 4)])
def test_validity_model_size_is_exact(hidden, layers):
    cfg = ValidityModelConfig(hidden=hidden, layers=layers)
    model = ValidityModel(cfg)
    assert validity_model_size(cfg) == (sum(p.numel() for p in model.parameters()), _linears(model))


@pytest.mark.parametrize(("features", "layers", "hidden", "blocks"), [(1, 6, 64, 2), (2, 1, 8, 1), (5, 3, 7, 1),
                                                                       (94, 5, 16, 2), (7, 4, 3, 3)])
def test_flow_size_is_exact(features, layers, hidden, blocks):
    cfg = FlowConfig(num_layers=layers, hidden=hidden, blocks=blocks)
    flow = DensityFlow(features, cfg)
    assert flow_size(features, cfg) == (flow.num_parameters(), _linears(flow))


def test_the_thesis_flow_passes_the_guard_and_its_tenfold_width_does_not():
    thesis = FlowConfig(num_layers=749, hidden=94)  # the largest model the code documents (Table 4.2)
    assert flow_size(94, thesis)[0] < MAX_PARAMETERS
    with pytest.raises(ModelSizeError, match=r"FlowConfig\(num_layers=749, hidden=940, blocks=2\).*lower"):
        FlowConfig(num_layers=749, hidden=940)


def test_huge_configs_are_refused_before_building():
    with pytest.raises(ModelSizeError, match=r"ValidityModelConfig\(hidden=16384, layers=64\): a model of "
                                             r"[\d,]+ parameters is above .*; lower hidden or layers"):
        ValidityModelConfig(**HUGE_VALIDITY)
    with pytest.raises(ModelSizeError, match="FlowConfig.*parameters"):
        FlowConfig(hidden=100_000_000)
    with pytest.raises(ModelSizeError, match="NetworkConfig.*parameters"):
        network_config("relational", hidden_channels=16384, relation_layers=64)
    with pytest.raises(ModelSizeError, match="layers is above"):  # few parameters, but millions of modules
        ValidityModelConfig(hidden=1, layers=10_000_000)
    with pytest.raises(ModelSizeError, match=r"DensityFlow\(features=1000000000\)"):
        DensityFlow(10 ** 9, FlowConfig(num_layers=2, hidden=4, blocks=1))


@pytest.fixture(scope="module")
def bc_with_validity(tmp_path_factory):
    pol = BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)),
                   validity=ValidityModel(ValidityModelConfig(hidden=8, layers=1)))
    return pol.save(tmp_path_factory.mktemp("guard") / "bc.pt")


def _rewrite(src, dst, edit):
    payload = torch.load(src, weights_only=True)
    edit(payload)
    torch.save(payload, dst)
    return dst


def test_bc_checkpoint_with_a_huge_validity_model_is_refused(bc_with_validity, tmp_path):
    path = _rewrite(bc_with_validity, tmp_path / "huge.pt",
                    lambda p: p["meta"]["validity_model"]["config"].update(HUGE_VALIDITY))
    with pytest.raises(CheckpointError, match=r"huge.pt: .*hidden=16384, layers=64.*lower hidden or layers"):
        BCPolicy.load(path)


def test_bc_checkpoint_with_a_huge_network_is_refused(bc_with_validity, tmp_path):
    path = _rewrite(bc_with_validity, tmp_path / "huge.pt",
                    lambda p: p["config"].update(hidden_channels=16384, surface_blocks=2))
    with pytest.raises(CheckpointError, match=r"huge.pt: .*NetworkConfig\(hidden_channels=16384"):
        BCPolicy.load(path)


@pytest.fixture(scope="module")
def flow_scorer(tmp_path_factory):
    cfg = FeasibilityConfig(method="flow", vectors="validity", flow=FlowConfig(num_layers=2, hidden=4, blocks=1),
                            validity_model=ValidityModelConfig(hidden=8, layers=1))
    scorer = FeasibilityScorer(cfg, 0.0, validity=ValidityModel(cfg.validity_model),
                               flow=DensityFlow(3, cfg.flow))
    return scorer.save(tmp_path_factory.mktemp("guard") / "scorer.pt")


@pytest.mark.parametrize(("what", "edit"), [
    ("validity model", lambda p: p["validity_model"]["config"].update(HUGE_VALIDITY)),
    ("validity config", lambda p: p["config"]["validity_model"].update(HUGE_VALIDITY)),
    ("flow config", lambda p: p["config"]["flow"].update(hidden=16384, num_layers=64)),
    ("flow features", lambda p: p["flow"].update(features=10 ** 9)),
])
def test_scorer_with_a_huge_validity_model_or_flow_is_refused(flow_scorer, tmp_path, what, edit):
    assert FeasibilityScorer.load(flow_scorer).flow is not None  # the unedited file loads
    path = _rewrite(flow_scorer, tmp_path / "huge.pt", edit)
    with pytest.raises(CheckpointError, match=r"huge.pt: .*(parameters|layers) is above the size guard"):
        FeasibilityScorer.load(path)


def test_guard_error_is_a_value_error_with_one_line():
    with pytest.raises(ValueError) as info:
        dataclasses.replace(ValidityModelConfig(), hidden=10 ** 6)
    assert "\n" not in str(info.value)


def test_validity_model_from_plain_refuses_a_huge_config_unbuilt():
    plain = ValidityModel(ValidityModelConfig(hidden=8, layers=1)).to_plain()
    plain["config"].update(HUGE_VALIDITY)
    with pytest.raises(ModelSizeError, match="hidden=16384, layers=64"):
        ValidityModel.from_plain(plain)
    plain["config"].update(hidden=9, layers=1)  # allowed, but the weights are of hidden=8
    with pytest.raises(ValueError, match=r"ValidityModel.from_plain: not a stored validity model \(RuntimeError"):
        ValidityModel.from_plain(plain)
