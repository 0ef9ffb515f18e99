"""A user-defined policy class runs through ``agents.evaluate`` with no glue: the README's example, as written."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[3] / "README.md"


def _example() -> str:
    text = README.read_text()
    section = text.split("## Plug in your own policy", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_policy_example_runs_as_written():
    code = _example()
    assert 8 <= len(code.strip().splitlines()) <= 14  # "about ten lines"
    scope: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), scope)
    stats = scope["stats"]
    assert stats.episodes == 20 and stats.invalid_rate == 0.0  # it picks from the action mask
    assert abs(stats.success_rate + stats.dead_end_rate - 1.0) < 1e-9
    assert sum(d["episodes"] for d in stats.by_size.values()) == 20
    assert "20 episodes: success" in out.getvalue()
