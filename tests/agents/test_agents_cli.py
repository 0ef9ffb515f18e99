"""The asp-gym command: agents subcommands and the other layers' registration."""

import json

import pytest

from agents import cli


def test_parser_has_every_layer():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = set(sub.choices)
    assert {"train", "plan", "evaluate", "demo"} <= names
    assert {"generate", "dataset-stats"} <= names  # experts.cli
    assert {"sample", "render", "env-demo"} <= names  # asp_gym.cli


@pytest.mark.slow
def test_train_plan_evaluate(tiny_dataset_dir, tmp_path, capsys):
    ckpt = tmp_path / "m.pt"
    assert cli.main(["train", str(tiny_dataset_dir), "--out", str(ckpt), "--epochs", "1", "--no-progress",
                     "--variant", "improved", "--threads", "1", "--validity"]) == 0
    assert ckpt.exists() and "fitted the validity model" in capsys.readouterr().out
    import experts

    rec = next(r for r in experts.load_dataset(tiny_dataset_dir) if r.feasible)
    asm = tmp_path / "a.json"
    asm.write_text(rec.assembly.to_json())
    capsys.readouterr()
    assert cli.main(["plan", str(ckpt), str(asm), "--json", "--replay", "--threshold", "0.0"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["num_parts"] == rec.num_parts and out["sequences"] and "replay" in out
    assert cli.main(["plan", str(ckpt), str(asm), "--json", "--head", "expert", "--threshold", "0.0"]) == 0
    assert json.loads(capsys.readouterr().out)["sequences"]
    assert cli.main(["evaluate", str(ckpt), "--dataset", str(tiny_dataset_dir), "--max-assemblies", "5"]) == 0
    assert "seq AUC" in capsys.readouterr().out
    assert cli.main(["evaluate", str(ckpt), "--episodes", "3"]) == 0
    assert "episodes" in capsys.readouterr().out


def test_errors_are_reported(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"junk")
    asm = tmp_path / "a.json"
    asm.write_text("{}")
    assert cli.main(["plan", str(bad), str(asm)]) == 1
    assert "bad.pt" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_runs_end_to_end_on_a_tiny_budget(tmp_path):
    import io

    stream = io.StringIO()
    summary = cli.run_demo(tmp_path / "demo", num_assemblies=60, epochs=1, stream=stream, validity_min_steps=100)
    text = stream.getvalue()
    assert "[demo] dataset: 60 assemblies" in text and "with validity pruning" in text
    assert "learned validity model" in text and (tmp_path / "demo" / "model_validity.pt").exists()
    assert summary["learned_validity_report"]["replay_success"] is not None
    assert (tmp_path / "demo" / "model.pt").exists() and (tmp_path / "demo" / "demo.json").exists()
    assert summary["report"]["by_size"] and summary["validated_report"]["replay_success"] is not None
    # a second run reuses the generated dataset
    again = cli.run_demo(tmp_path / "demo", num_assemblies=60, epochs=1, stream=io.StringIO(),
                         validity_min_steps=100)
    assert again["dataset"] == summary["dataset"]
