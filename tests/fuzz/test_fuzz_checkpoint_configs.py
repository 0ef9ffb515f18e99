"""Fuzzing the config fields stored in every checkpoint kind (issue 19): a hostile value in any field of a
BC checkpoint's network / validity model / search config, a feasibility scorer's config, flow or validity
model, or an RL policy's config, network or env options either loads or raises CheckpointError (the
message names the file, one line) -- never a MemoryError, another exception, or a model built until memory
runs out (the size guard, agents/size_guard.py, measures every config before anything is built)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest
import torch
from fuzz_strategies import fuzz_settings, hostile_field_value
from hypothesis import given
from hypothesis import strategies as st
from stable_baselines3.common.vec_env import DummyVecEnv

from agents import BCPolicy, network_config
from agents.checkpoint import CheckpointError
from agents.feasibility.config import FeasibilityConfig, FlowConfig
from agents.feasibility.flow import DensityFlow
from agents.feasibility.scorer import FeasibilityScorer
from agents.model import GraphAssemblyNetwork
from agents.rl import RLConfig, RLPolicy
from agents.rl.models import build_model, rl_network_config
from agents.validity_model import ValidityModel, ValidityModelConfig
from asp_gym.envs.assembly_seq import AssemblySeqEnv


class _File(tuple):
    """``(path, loader, config field paths)`` with a short repr."""

    def __repr__(self) -> str:
        return f"<{self[0].name}>"


def _fields(doc, prefix: tuple, depth: int = 2) -> list[tuple]:
    """Paths of the scalar fields under ``doc`` (nested dicts to ``depth`` levels)."""
    out = []
    for k, v in doc.items():
        if isinstance(v, dict) and depth > 0:
            out += _fields(v, (*prefix, k), depth - 1)
        elif not isinstance(v, (dict, torch.Tensor)):
            out.append((*prefix, k))
    return out


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, _File]:
    root = tmp_path_factory.mktemp("fuzz-configs")
    vm = ValidityModel(ValidityModelConfig(hidden=8, layers=1))
    bc = BCPolicy(GraphAssemblyNetwork(network_config("thesis", hidden_channels=8)), validity=vm).save(root / "bc.pt")
    p = torch.load(bc, weights_only=True)
    bc_fields = (_fields(p["config"], ("config",)) + _fields(p["meta"]["validity_model"]["config"],
                                                               ("meta", "validity_model", "config"))
                 + _fields(p["meta"]["search"], ("meta", "search")))
    cfg = FeasibilityConfig(method="flow", vectors="validity", flow=FlowConfig(num_layers=2, hidden=4, blocks=1),
                            validity_model=vm.config)
    sc = FeasibilityScorer(cfg, 0.0, validity=vm, flow=DensityFlow(3, cfg.flow)).save(root / "scorer.pt")
    p = torch.load(sc, weights_only=True)
    sc_fields = (_fields(p["config"], ("config",)) + _fields(p["validity_model"]["config"],
                                                             ("validity_model", "config")) + [("flow", "features")])
    rcfg = RLConfig(n_envs=1, progress=False)
    env = AssemblySeqEnv(max_parts=3, min_parts=2, workspace_features=True, geometry_features=True)
    net = rl_network_config("compact")
    model = build_model("maskable_ppo", DummyVecEnv([lambda: env]), rcfg, net, for_loading=True)
    rl = RLPolicy(model, "maskable_ppo", rcfg, network=net, robot=env.robot,
                  env_options={"min_parts": 2, "max_parts": 3, "workspace_features": True,
                               "geometry_features": True}).save(root / "rl.pt")
    p = torch.load(rl, weights_only=True)
    rl_fields = _fields(p["config"], ("config",)) + _fields(p["network"], ("network",)) + _fields(p["env"], ("env",))
    return {"bc": _File((bc, BCPolicy.load, bc_fields)), "scorer": _File((sc, FeasibilityScorer.load, sc_fields)),
            "rl": _File((rl, RLPolicy.load, rl_fields))}


def test_the_unedited_files_load_and_every_config_is_fuzzed(files):
    for path, load, fields in files.values():
        load(path)
        assert len(fields) >= 8
    assert ("meta", "validity_model", "config", "hidden") in files["bc"][2]
    assert ("config", "flow", "hidden") in files["scorer"][2] and ("config", "batch_size") in files["rl"][2]


@fuzz_settings(0.5)
@given(data=st.data())
def test_hostile_config_values_load_or_raise_checkpoint_error(files, data):
    kind = data.draw(st.sampled_from(sorted(files)), label="kind")
    src, load, fields = files[kind]
    where = data.draw(st.sampled_from(fields), label="field")
    value = data.draw(hostile_field_value, label="value")
    payload = torch.load(src, weights_only=True)
    _get(payload, where[:-1])[where[-1]] = value
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / src.name
        torch.save(payload, path)
        try:
            load(path)
        except CheckpointError as exc:
            assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc), str(exc)


@fuzz_settings(0.5)
@given(field=st.sampled_from(sorted(ValidityModelConfig.__dataclass_fields__)), value=hostile_field_value)
def test_validity_model_from_plain_raises_value_error_or_loads(field, value):
    plain = ValidityModel(ValidityModelConfig(hidden=8, layers=1)).to_plain()
    plain["config"][field] = value
    try:
        ValidityModel.from_plain(plain)
    except ValueError as exc:  # a field check, the size guard, or weights that do not fit the config
        assert "\n" not in str(exc), str(exc)
