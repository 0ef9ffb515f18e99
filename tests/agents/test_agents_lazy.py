"""Names loaded on first use (agents/_lazy.py), as agents and agents.rl use them."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import pytest

from agents._lazy import lazy_exports


def test_a_name_loads_from_its_module_once_and_stays_in_the_namespace():
    ns = {"__all__": ["sqrt"]}
    getattr_, dir_ = lazy_exports("pkg", {"sqrt": "math"}, ns)
    assert getattr_("sqrt") is math.sqrt and ns["sqrt"] is math.sqrt
    assert dir_() == ["__all__", "sqrt"]


def test_an_unknown_name_is_an_attribute_error_naming_the_package():
    getattr_, _ = lazy_exports("pkg", {}, {})
    with pytest.raises(AttributeError, match="module 'pkg' has no attribute 'nope'"):
        getattr_("nope")


def test_submodules_resolve_only_when_asked_and_a_broken_one_is_not_hidden():
    with pytest.raises(AttributeError):
        lazy_exports("agents", {}, {})[0]("metrics")
    getattr_, _ = lazy_exports("agents", {}, {}, submodules=True)
    assert getattr_("metrics").__name__ == "agents.metrics"
    with pytest.raises(AttributeError, match="has no attribute 'no_such_module'"):
        getattr_("no_such_module")
    with pytest.raises(ModuleNotFoundError, match="no_such_top_level"):  # the package exists, the module not
        lazy_exports("no_such_top_level", {}, {}, submodules=True)[0]("x")


def test_agents_and_agents_rl_import_no_torch_until_a_name_is_used():
    code = textwrap.dedent("""
        import sys
        import agents, agents.rl
        assert "torch" not in sys.modules, "import agents loaded torch"
        assert {"train_bc", "plan"} <= set(dir(agents)) and "train_rl" in dir(agents.rl)
        assert agents.metrics.__name__ == "agents.metrics"
        from agents.policies import RandomPolicy
        assert agents.RandomPolicy is RandomPolicy and vars(agents)["RandomPolicy"] is RandomPolicy
        from agents.rl.config import RLConfig
        assert agents.rl.RLConfig is RLConfig and agents.RLConfig is RLConfig
        for mod, name in ((agents, "nope"), (agents.rl, "metrics")):
            try:
                getattr(mod, name)
            except AttributeError as exc:
                assert f"module {mod.__name__!r} has no attribute {name!r}" in str(exc), exc
            else:
                raise AssertionError(f"{mod.__name__}.{name} resolved")
    """)
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
