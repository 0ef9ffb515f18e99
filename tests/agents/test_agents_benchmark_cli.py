"""asp-gym benchmark: the same figures as agents.benchmark, JSON written atomically, one-line errors."""

import inspect
import json
from pathlib import Path

import benchmark_policies as bp
import pytest

import agents
from agents import cli
from agents.benchmark_result import TIMING_FIELDS
from asp_gym.errors import EXIT_OUTPUT, EXIT_USAGE

ROOT = Path(__file__).resolve().parents[2]


def test_the_support_policy_is_the_readmes_first_valid_part():
    assert inspect.getsource(bp.FirstValidPart).strip() in (ROOT / "README.md").read_text()


def _figures(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows]


def test_cli_figures_equal_the_api_figures(tiny_dataset_dir, tmp_path, capsys):
    out = tmp_path / "res" / "bench.json"
    code = cli.main(["benchmark", "--policy", "benchmark_policies:FirstValidPart", "--dataset",
                     str(tiny_dataset_dir), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    api = agents.benchmark(bp.FirstValidPart, records=tiny_dataset_dir)
    got = json.loads(out.read_text())
    assert _figures(got["rows"]) == _figures(json.loads(api.to_json())["rows"])
    assert got["meta"]["command"].startswith("asp-gym benchmark --policy benchmark_policies:FirstValidPart --dataset")
    assert api.markdown().splitlines()[:3] == printed.splitlines()[:3]  # header and the greedy row
    assert f"wrote {out}" in printed and not list(out.parent.glob(".*.tmp"))


@pytest.mark.parametrize(("spec", "expected"), [
    ("benchmark_policies", "expected pkg.module:name"),
    ("benchmark_policies:", "expected pkg.module:name"),
    ("no_such_module_h9:make", "no module named 'no_such_module_h9'; install it or put its directory on PYTHONPATH"),
    ("benchmark_policies:Missing", "module benchmark_policies has no attribute 'Missing'"),
    ("benchmark_policies:NOT_A_POLICY", "NOT_A_POLICY (a int value) is not a policy"),
])
def test_bad_policy_specs_are_one_line(tiny_dataset_dir, capsys, spec, expected):
    code = cli.main(["benchmark", "--policy", spec, "--dataset", str(tiny_dataset_dir)])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE and err.count("\n") == 1, err
    assert err.startswith("asp-gym benchmark: error: --policy") and expected in err


def test_a_bad_out_path_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    def unreachable(*args, **kwargs):
        raise AssertionError("benchmark did work before checking --out")

    import agents.benchmark_cli as bcli

    monkeypatch.setattr(bcli, "load_policy_spec", unreachable)
    (tmp_path / "bench.json").mkdir()
    code = cli.main(["benchmark", "--policy", "benchmark_policies:FirstValidPart", "--out", str(tmp_path / "bench.json")])
    err = capsys.readouterr().err
    assert code == EXIT_OUTPUT and "is a directory" in err and err.count("\n") == 1
