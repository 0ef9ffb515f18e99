"""benchmarks/feasibility_models.py: scorer names map to FeasibilityConfig changes, a scorer is given only
the models it needs, for one robot."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def fm(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks import feasibility_models

    return feasibility_models


@pytest.mark.parametrize("name, changes, config_name", [
    ("validity", {"method": "validity"}, "validity"),
    ("flow[validity]", {"method": "flow", "vectors": "validity"}, "flow[validity]"),
    ("ocsvm[latent, thesis]", {"method": "ocsvm", "vectors": "latent", "network": "thesis"}, "ocsvm[latent, thesis]"),
    ("flow[latent]", {"method": "flow", "vectors": "latent", "network": "relational"}, "flow[latent, relational]"),
    ("set_size[binary, relational]", {"method": "set_size", "set_size": {"binary": True}, "network": "relational"},
     "set_size[binary, relational]"),
    (" set_size[single] ", {"method": "set_size", "set_size": {"binary": False}, "network": "thesis"}, "set_size[single, thesis]"),
])
def test_scorer_names_are_config_changes(fm, name, changes, config_name):
    from agents.feasibility import FeasibilityConfig
    from asp_gym.overrides import with_changes

    assert fm.parse_scorer(name) == changes
    assert with_changes(FeasibilityConfig(), changes, where="test").name == config_name  # the config names the scorer back


def test_an_unknown_scorer_is_a_one_line_error(fm):
    with pytest.raises(SystemExit, match=r"^--scorers: unknown scorer 'svm\[latent\]'$"):
        fm.parse_scorer("svm[latent]")


def test_given_models_belong_to_one_robot(fm):
    from agents.bc_policy import RobotMismatchError
    from asp_gym.sim.robot import get_robot

    given = fm.GivenModels(None, None, get_robot("iiwa7"))
    given.check_robot("iiwa7")
    with pytest.raises(RobotMismatchError, match="trained for robot 'iiwa7', the records are of 'iiwa14'"):
        given.check_robot("iiwa14", where="records")
