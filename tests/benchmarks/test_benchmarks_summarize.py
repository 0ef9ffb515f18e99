"""The READMEs' result sections are exactly what benchmarks/summarize.py builds from the committed result
files: no figure in them is typed by hand or left stale."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_readmes_match_the_result_files():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.summarize", "--check"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_every_result_file_names_its_command_and_links_resolve():
    results = sorted((ROOT / "benchmarks" / "results").glob("*.json"))
    assert results, "no committed result files"
    for path in results:
        res = json.loads(path.read_text())
        assert res["command"].startswith(".venv/bin/python -m benchmarks."), path
        module = res["command"].split()[2]
        assert (ROOT / (module.replace(".", "/") + ".py")).is_file(), path  # the module that wrote it exists
        assert path.with_suffix(".md").is_file(), path
    for readme in (ROOT / "README.md", ROOT / "benchmarks" / "README.md"):
        for link in re.findall(r"\]\(((?:benchmarks/)?results/[^)]+)\)", readme.read_text()):
            target = (readme.parent / link).resolve()
            assert target.is_file(), f"{readme}: broken link {link}"


def test_each_section_names_the_script_that_wrote_its_result():
    text = (ROOT / "benchmarks" / "README.md").read_text()
    pairs = re.findall(r"Script `benchmarks/([\w/]+\.py)`; result files `benchmarks/results/(\w+)\.json`", text)
    assert len(pairs) >= 10 and ("feasibility_binary.py", "feasibility_binary") in pairs
    for script, name in pairs:
        module = json.loads((ROOT / "benchmarks" / "results" / f"{name}.json").read_text())["command"].split()[2]
        assert script == module.removeprefix("benchmarks.").replace(".", "/") + ".py", name


def test_readme_prose_states_the_figures_it_stands_next_to():
    """The feasibility prose quotes the latent scorers' AUC range from feasibility.json; the leaderboard shows the
    invalid-action endings and the oracle-search range it states; the one-seed RL table keeps its plan times."""
    res = json.loads((ROOT / "benchmarks" / "results" / "feasibility.json").read_text())
    per = res["by_train_size"]
    aucs = [per[n][s]["by_test_size"][n]["roc_auc"] for s in res["scorers"] if "[latent, thesis]" in s
            for n in ("5", "6") if per[n].get(s)]
    text = (ROOT / "README.md").read_text()
    assert f"ROC AUC {min(aucs):.2f}-{max(aucs):.2f}; chance is 0.5" in text
    assert "about chance" not in text
    lb = json.loads((ROOT / "benchmarks" / "results" / "leaderboard.json").read_text())
    ppo = next(r for r in lb["rows"] if r["agent"] == "ppo-graph")["results"]["test"]
    row = next(line for line in text.splitlines() if line.startswith("| ppo-graph |"))
    assert f"{100 * ppo['greedy']['invalid']:.1f}%" in row  # the invalid-action endings stand in the README
    oracle = [r["results"]["test"]["oracle search"]["success"] for r in lb["rows"]
              if "oracle search" in r["results"]["test"]]
    assert f"to {100 * min(oracle):.1f}%-{100 * max(oracle):.1f}%: it measures the simulator" in text
    bench = (ROOT / "benchmarks" / "README.md").read_text()  # the one-seed table keeps its invalid column
    rl = json.loads((ROOT / "benchmarks" / "results" / "bc_vs_rl.json").read_text())["jobs"]
    row = next(line for line in bench.splitlines() if line.startswith("| PPO + graph |"))
    assert f"| {100 * rl['ppo_graph']['greedy']['invalid_rate']:.1f}% |" in row


def test_result_files_record_the_script_not_the_machines_checkout_path(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from benchmarks._common import script_name

    assert script_name("/home/u/asp_gym/benchmarks/feasibility.py") == "benchmarks/feasibility.py"
    for path in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        argv = (json.loads(path.read_text()).get("environment") or {}).get("argv") or []
        assert not argv or not argv[0].startswith("/"), (path.name, argv[0])
