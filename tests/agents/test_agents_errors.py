"""Exit codes: each package owns the codes of its errors (asp_gym.errors, experts.errors, agents.errors)."""

from __future__ import annotations

import re

import pytest

import agents.checkpoint
import asp_gym.errors as base
import experts
from agents import errors as agent_errors
from asp_gym.errors import AspGymError, exit_code_for
from experts import errors as expert_errors

PACKAGES = (base, expert_errors, agent_errors)


def test_the_lowest_layer_names_no_code_of_a_higher_one():
    # issue 18: asp_gym/errors.py owned EXIT_DATASET, EXIT_CHECKPOINT and EXIT_BUSY
    for name in ("EXIT_DATASET", "EXIT_CHECKPOINT", "EXIT_BUSY"):
        assert not hasattr(base, name) and name not in base.__all__


def test_codes_keep_their_numbers_and_are_distinct_across_packages():
    assert (expert_errors.EXIT_DATASET, expert_errors.EXIT_BUSY, agent_errors.EXIT_CHECKPOINT) == (4, 7, 5)
    codes = {f"{m.__name__}.{n}": getattr(m, n) for m in PACKAGES for n in m.__all__ if n.startswith("EXIT_")}
    assert len(codes) == 11 and len(set(codes.values())) == len(codes), codes


@pytest.mark.parametrize("exc,code", [
    (expert_errors.DatasetError("d: no manifest"), 4),
    (expert_errors.DatasetLockedError("d: busy"), 7),
    (agent_errors.CheckpointError("m.pt: corrupt"), 5),
    (agent_errors.CheckpointNotFoundError("m.pt: missing"), 5),
])
def test_exit_code_for_reads_each_package_error_from_its_attribute(exc, code):
    assert isinstance(exc, AspGymError) and exit_code_for(exc) == code


def test_a_third_party_error_brings_its_own_code():
    class PluginError(AspGymError):
        exit_code = 42

    assert exit_code_for(PluginError("x")) == 42


def test_the_classes_are_the_ones_exported_before():
    assert experts.DatasetError is expert_errors.DatasetError
    assert experts.DatasetLockedError is expert_errors.DatasetLockedError
    assert agents.checkpoint.CheckpointError is agent_errors.CheckpointError
    assert agents.checkpoint.CheckpointNotFoundError is agent_errors.CheckpointNotFoundError


@pytest.mark.parametrize("module", [expert_errors, agent_errors])
def test_each_package_documents_its_table(module):
    for name in module.__all__:
        obj = getattr(module, name)
        if isinstance(obj, type):
            assert re.search(rf"^{obj.exit_code}\s+:class:`{name}`", module.__doc__, re.M), name
