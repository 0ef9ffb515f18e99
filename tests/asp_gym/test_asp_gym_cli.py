import json

import pytest
from helpers import t_joint_with_bracket

from asp_gym import Assembly
from asp_gym.cli import env_demo, main


def test_sample_prints_valid_json(capsys):
    assert main(["sample", "--num", "3", "--seed", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3
    for line in lines:
        assert json.loads(line)["schema"] == "asp_gym.assembly"
        Assembly.from_json(line)


def test_check_reports_first_placements(tmp_path, capsys):
    path = tmp_path / "a.json"
    path.write_text(t_joint_with_bracket().to_json())
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "valid first placements: [0, 2]" in out


def test_check_rejects_bad_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"version": 1, "parts": [{"type": "gear", "x_mm": 500, "y_mm": 0}]}')
    with pytest.raises(ValueError, match="part 0: field 'type'"):
        main(["check", str(path)])


def test_render_and_env_demo_write_pngs(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(t_joint_with_bracket().to_json())
    out = tmp_path / "a.png"
    assert main(["render", str(path), "--out", str(out), "--height", "96", "--width", "128"]) == 0
    assert out.stat().st_size > 1000
    summary = env_demo(tmp_path / "demo", episodes=3, seed=0)
    assert summary["episodes"] == 3
    assert (tmp_path / "demo" / "scene.png").stat().st_size > 1000
