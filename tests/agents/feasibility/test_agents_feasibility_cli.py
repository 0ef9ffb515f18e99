"""``asp-gym feasibility fit|score`` on a real tiny dataset."""

from __future__ import annotations

import json
import shutil

import pytest

import experts
from agents import FeasibilityScorer, cli
from agents.errors import EXIT_CHECKPOINT
from asp_gym.errors import EXIT_OUTPUT

QUICK = ["--method", "flow", "--input", "validity", "--flow-epochs", "3", "--flow-num-layers", "2",
         "--flow-hidden", "8", "--validity-min-steps", "100", "--validity-hidden", "16", "--validity-layers",
         "1", "--no-progress"]


def test_fit_then_score_files_and_a_dataset(tiny_dataset_dir, tiny_dataset, tmp_path, capsys):
    out = tmp_path / "scorer.pt"
    assert cli.main(["feasibility", "fit", str(tiny_dataset_dir), "--out", str(out), *QUICK]) == 0
    line = capsys.readouterr().out
    assert "fitted flow[validity]" in line and str(out) in line
    scorer = FeasibilityScorer.load(out)
    assert scorer.config.flow.epochs == 3 and scorer.config.validity_model.min_steps == 100
    f = tmp_path / "a.json"
    f.write_text(tiny_dataset[0].assembly.to_json())
    assert cli.main(["feasibility", "score", str(out), str(f), "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip())
    assert row["score"] == scorer(tiny_dataset[0].assembly)
    assert row["feasible_predicted"] == (row["score"] >= scorer.threshold)
    assert cli.main(["feasibility", "score", str(out), "--dataset", str(tiny_dataset_dir)]) == 0
    assert "ROC AUC" in capsys.readouterr().out


def test_fit_refuses_a_directory_as_output_before_any_work(tiny_dataset_dir, tmp_path, capsys):
    assert cli.main(["feasibility", "fit", str(tiny_dataset_dir), "--out", str(tmp_path), *QUICK]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a directory" in err
    assert list(tmp_path.iterdir()) == []


def test_fit_refuses_an_out_inside_its_dataset(tiny_dataset_dir, tmp_path, monkeypatch, capsys):
    data = shutil.copytree(tiny_dataset_dir, tmp_path / "d")
    manifest = (data / "manifest.json").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["feasibility", "fit", "d", "--out", "d/manifest.json", *QUICK]) == EXIT_OUTPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "d/manifest.json: the feasibility scorer would be written inside the input " \
        "directory d" in err
    assert (data / "manifest.json").read_bytes() == manifest and len(experts.load_dataset(data)) == 60


def test_score_needs_something_to_score_and_a_scorer_file(tmp_path, capsys):
    assert cli.main(["feasibility", "score", str(tmp_path / "none.pt")]) != 0
    assert "give assembly JSON files or --dataset" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    f = tmp_path / "a.json"
    f.write_text("{}")
    assert cli.main(["feasibility", "score", str(bad), str(f)]) == EXIT_CHECKPOINT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.pt" in err


@pytest.fixture(scope="module")
def random_scorer_file(tmp_path_factory):
    """A validity scorer for iiwa7 around a real validity network with seeded random weights (no fitting)."""
    from random_validity import random_validity

    from agents.feasibility import FeasibilityConfig

    path = tmp_path_factory.mktemp("scorer") / "scorer.pt"
    FeasibilityScorer(FeasibilityConfig(), 0.5, validity=random_validity(0)).save(path)
    return path


def test_score_a_24_part_assembly_within_the_search_budget(random_scorer_file, tmp_path, capsys):
    """The 2^24-state dynamic programme is never built (it asked for 24 GiB); the search's budget bounds it."""
    from random_validity import generated_assembly

    a = generated_assembly(24, 0)
    f = tmp_path / "a24.json"
    f.write_text(a.to_json())
    assert cli.main(["feasibility", "score", str(random_scorer_file), str(f), "--json", "--max-states", "2000"]) == 0
    row = json.loads(capsys.readouterr().out.strip())
    scorer = FeasibilityScorer.load(random_scorer_file)
    scorer.max_states = 2000
    assert 0.0 <= row["score"] <= 1.0 and row["score"] == scorer(a)


def test_score_refuses_a_dataset_of_another_robot(random_scorer_file, offset_dataset_dir, capsys):
    code = cli.main(["feasibility", "score", str(random_scorer_file), "--dataset", str(offset_dataset_dir)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "fitted for robot 'iiwa7'" in err and "'iiwa7_offset'" in err


@pytest.mark.parametrize("flags, match", [(["--max-assemblies", "0"], "--max-assemblies 0: must be >= 1"),
                                          (["--max-states", "0"], "--max-states 0: must be in")])
def test_score_refuses_empty_budgets(random_scorer_file, tiny_dataset_dir, capsys, flags, match):
    assert cli.main(["feasibility", "score", str(random_scorer_file), "--dataset", str(tiny_dataset_dir),
                     *flags]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and match in err


def test_fit_on_an_all_infeasible_dataset_says_so(infeasible_dataset_dir, tmp_path, capsys):
    assert cli.main(["feasibility", "fit", str(infeasible_dataset_dir), "--out", str(tmp_path / "s.pt"),
                     *QUICK]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "all 4 are infeasible" in err and "--infeasible-fraction" in err
    assert not (tmp_path / "s.pt").exists()


@pytest.mark.parametrize(("flags", "expect"), [
    ([], {}),
    (["--method", "ocsvm", "--vectors", "latent", "--ocsvm-nu", "0.3"],
     {"method": "ocsvm", "vectors": "latent", "ocsvm": {"nu": 0.3}}),
    (["--method", "ocsvm", "--input", "latent"], {"method": "ocsvm", "vectors": "latent"}),  # the former flag
    (["--method", "set_size", "--set-size-binary", "--network", "thesis"],
     {"method": "set_size", "set_size": {"binary": True}, "network": "thesis"}),
    (["--method", "set_size", "--binary"], {"method": "set_size", "set_size": {"binary": True}}),  # the former flag
    (["--flow-num-layers", "3", "--validity-hidden", "16"], {"flow": {"num_layers": 3}, "validity_model": {"hidden": 16}}),
])
def test_fit_flags_map_onto_the_nested_config(flags, expect):
    from agents.feasibility.cli import config_from_arguments
    from agents.feasibility.config import FeasibilityConfig
    from asp_gym import with_changes

    args = cli.build_parser().parse_args(["feasibility", "fit", "data", *flags])
    assert config_from_arguments(args) == with_changes(FeasibilityConfig(), expect, where="test")


def test_fit_flags_that_contradict_each_other_fail_in_one_line(tmp_path, capsys):
    code = cli.main(["feasibility", "fit", str(tmp_path / "data"), "--out", str(tmp_path / "s.pt"), "--binary"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "set_size.binary=True applies to method='set_size' only" in err


def test_fit_on_a_frames3d_dataset_takes_that_levels_defaults(tmp_path, capsys):
    path = tmp_path / "frames3d"
    experts.generate_dataset(path, 12, level="frames3d", min_parts=3, max_parts=4, workers=1, progress=False,
                             seed=2, shard_size=12)
    out = tmp_path / "scorer3d.pt"
    flags = ["--bc-epochs", "1", "--flow-epochs", "2", "--flow-num-layers", "2", "--flow-hidden", "8", "--no-progress",
             "--validity-min-steps", "60", "--validity-hidden", "32"]
    assert cli.main(["feasibility", "fit", str(path), "--out", str(out), *flags]) == 0
    assert "fitted validity" in capsys.readouterr().out
    assert cli.main(["feasibility", "score", str(out), "--dataset", str(path)]) == 0
    assert "ROC AUC" in capsys.readouterr().out
