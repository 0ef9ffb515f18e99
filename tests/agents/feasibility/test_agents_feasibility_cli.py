"""``asp-gym feasibility fit|score`` on a real tiny dataset."""

from __future__ import annotations

import json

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
