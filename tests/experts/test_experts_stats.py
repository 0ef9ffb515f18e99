"""The dataset card (experts/stats.py): the CLI command, its output paths, known statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experts import GenerationConfig, generate_dataset, load_dataset
from experts.cli import main as cli_main


def test_dataset_stats_card(tmp_path):
    path = tmp_path / "cli"
    generate_dataset(path, 12, GenerationConfig(infeasible_fraction=0.25, max_parts=6, seed=3, workers=1,
                                                shard_size=6), progress=False)
    assert cli_main(["dataset-stats", str(path)]) == 0
    card = (path / "card" / "card.md").read_text()
    for heading in ("## Counts", "## By size", "## Part-type mix", "## Surface distances", "![fig5_2.png]"):
        assert heading in card
    for png in ("parts_per_assembly", "part_type_mix", "orders_by_size", "max_distance_by_size",
                "min_distance_vs_feasibility", "fig5_2"):
        assert (path / "card" / f"{png}.png").stat().st_size > 1000
    stats = json.loads((path / "card" / "stats.json").read_text())
    assert stats["num_records"] == 12 and stats["num_feasible"] == 9
    assert stats["feasible_share"] == pytest.approx(0.75)
    out = tmp_path / "elsewhere"
    assert cli_main(["dataset-stats", str(path), "--out", str(out)]) == 0
    assert (out / "card.md").exists()


def test_dataset_stats_writes_no_card_into_the_dataset_but_its_own_folder(reference, tmp_path, capsys):
    import shutil

    from asp_gym.errors import EXIT_OUTPUT

    data = shutil.copytree(reference, tmp_path / "d")
    names = sorted(p.name for p in data.iterdir())
    for out in (data, data / "figures", data / "card" / ".." / "x"):
        assert cli_main(["dataset-stats", str(data), "--out", str(out)]) == EXIT_OUTPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"inside the input directory {data}" in err
    assert sorted(p.name for p in data.iterdir()) == names and len(load_dataset(data)) == 28
    assert cli_main(["dataset-stats", str(data), "--out", str(data / "card")]) == 0  # its documented default
    assert (data / "card" / "card.md").is_file() and len(load_dataset(data)) == 28


def test_surface_distance_stats_known_values():
    from asp_gym.assembly import Assembly, Part
    from asp_gym.parts import PartType
    from experts.stats import surface_distance_stats

    # two long profiles side by side (touching along their long faces), 180 x 20 mm each
    a = Assembly((Part(PartType.LONG_PROFILE, 500.0, 0.0), Part(PartType.LONG_PROFILE, 500.0, 20.0)))
    mx, mn = surface_distance_stats(a)
    assert mx == pytest.approx(18.0)  # left end of one to right end of the other
    assert mn == pytest.approx(2.0)  # long faces 2 cm apart (the touching pair, 0 cm, is excluded)
    single = Assembly((Part(PartType.SHORT_PROFILE, 500.0, 0.0),))
    assert all(np.isnan(surface_distance_stats(single)))


def test_dataset_stats_checks_its_paths_first(reference, tmp_path, capsys):
    from asp_gym.errors import EXIT_OUTPUT
    from experts.errors import EXIT_DATASET

    (tmp_path / "blocker").write_text("x")
    assert cli_main(["dataset-stats", str(reference), "--out", str(tmp_path / "blocker")]) == EXIT_OUTPUT
    assert "blocker: is a file" in capsys.readouterr().err
    assert cli_main(["dataset-stats", str(tmp_path / "blocker")]) == EXIT_DATASET
    assert "not a dataset directory" in capsys.readouterr().err
