"""The state's part inputs (agents/state_inputs.py): assembled-flags of bitmask states and the part inputs of a
batch of states of assemblies of different sizes, by hand; and the graph modules still hand on the names that
moved out of them."""

from __future__ import annotations

import torch
from toys import toy_assemblies

import agents.assembly_tensors as assembly_tensors
import agents.graph_data as graph_data
import agents.graph_data3d as graph_data3d
import agents.state_inputs as state_inputs
import agents.surface_inputs3d as surface_inputs3d
from agents.assembly_tensors import AssemblyTensors
from agents.features import FeatureConfig
from agents.state_inputs import part_inputs, state_flags


def test_state_flags_are_the_bits_of_each_state():
    flags = state_flags(torch.tensor([0, 0b101, 0b110]), 4)
    assert flags.dtype == torch.float32
    assert flags.tolist() == [[0, 0, 0, 0], [1, 0, 1, 0], [0, 1, 1, 0]]


def test_part_inputs_put_the_flag_first_and_zero_the_padding():
    cfg = FeatureConfig(pe_mode="none")
    toys = toy_assemblies()
    small, large = AssemblyTensors.from_assembly(toys[0]), AssemblyTensors.from_assembly(toys[2])  # 3 and 4 parts
    assert (small.num_parts, large.num_parts) == (3, 4)
    np_ = large.num_parts
    pstatic = torch.zeros(2, np_, cfg.part_dim - 1)
    pstatic[0, :small.num_parts] = small.part_x_static(cfg)
    pstatic[1] = large.part_x_static(cfg)
    states = torch.tensor([(1 << np_) - 1, 0b1])  # every bit set for the small one: its padding stays unflagged
    x = part_inputs([small, large], torch.tensor([0, 1]), states, pstatic, cfg)
    assert x.shape == (2, np_, cfg.part_dim)
    assert x[0, :, 0].tolist() == [1.0] * small.num_parts + [0.0] * (np_ - small.num_parts)
    assert x[1, :, 0].tolist() == [1.0] + [0.0] * (np_ - 1)
    assert torch.equal(x[..., 1:], pstatic)


def test_the_graph_modules_hand_on_the_moved_names():
    assert graph_data.AssemblyTensors is assembly_tensors.AssemblyTensors
    assert graph_data.state_flags is state_inputs.state_flags and graph_data.part_inputs is state_inputs.part_inputs
    assert graph_data3d.tensors_from_assembly3d is assembly_tensors.tensors_from_assembly3d
    assert graph_data3d.state_status is state_inputs.state_status
    assert graph_data3d.surface_pose_3d_m is surface_inputs3d.surface_pose_3d_m
    assert graph_data3d.surface_contact_3d_m is surface_inputs3d.surface_contact_3d_m
