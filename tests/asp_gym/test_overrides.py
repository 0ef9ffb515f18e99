"""asp_gym.overrides.with_changes: the one override rule (fields replaced and re-checked, unknown names
refused in one line, nested configs by instance or by a mapping of changes, the original never changed)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asp_gym import with_changes
from asp_gym.checks import check_int


@dataclass(frozen=True)
class Inner:
    """:param width: >= 1.
    :param name: any text."""

    width: int = 4
    name: str = "a"

    def __post_init__(self) -> None:
        check_int("Inner.width", self.width, lo=1)


@dataclass(frozen=True)
class Outer:
    """A toy configuration: three plain fields and a nested one."""

    count: int = 1
    rate: float = 0.5
    label: str = "x"
    inner: Inner = field(default_factory=Inner)
    derived: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        check_int("Outer.count", self.count, lo=0)


PLAIN = {"count": st.integers(0, 10**6), "rate": st.floats(allow_nan=False), "label": st.text(max_size=5)}
INNER = {"width": st.integers(1, 100), "name": st.text(max_size=5)}


@settings(max_examples=60, deadline=None)
@given(plain=st.fixed_dictionaries({}, optional=PLAIN), inner=st.none() | st.fixed_dictionaries({}, optional=INNER),
       as_instance=st.booleans())
def test_any_valid_subset_round_trips_and_the_original_is_unchanged(plain, inner, as_instance):
    base = Outer(count=2, inner=Inner(width=7, name="b"))
    before = dataclasses.asdict(base)
    changes = dict(plain)
    if inner is not None:
        changes["inner"] = dataclasses.replace(base.inner, **inner) if as_instance else inner
    out = with_changes(base, changes, where="f")
    assert dataclasses.asdict(base) == before  # never mutated
    for name in ("count", "rate", "label"):
        assert getattr(out, name) == plain.get(name, getattr(base, name))
    for name in ("width", "name"):  # a mapping changes the current nested value, not its defaults
        assert getattr(out.inner, name) == (inner or {}).get(name, getattr(base.inner, name))
    assert type(out) is Outer and type(out.inner) is Inner


@settings(max_examples=60, deadline=None)
@given(name=st.text(min_size=1, max_size=12).filter(lambda s: s not in {"count", "rate", "label", "inner"}))
def test_any_unknown_name_is_refused_in_one_line(name):
    base = Outer()
    with pytest.raises(ValueError) as exc:
        with_changes(base, {name: 1}, where="entry_point")
    msg = str(exc.value)
    assert msg.startswith(f"entry_point: unknown option {name!r}") and "\n" not in msg.replace(name, "")
    assert msg.endswith("the options are the fields of Outer: count, rate, label, inner")
    assert base == Outer()


def test_the_message_suggests_the_closest_field_and_names_nested_configs():
    with pytest.raises(ValueError, match=r"^f: unknown option 'lable' \(did you mean 'label'\?\); the options are "
                                         r"the fields of Outer: count, rate, label, inner$"):
        with_changes(Outer(), {"lable": "y"}, where="f")
    with pytest.raises(ValueError, match=r"^f, inner: unknown option 'widht' \(did you mean 'width'\?\); the "
                                         r"options are the fields of Inner: width, name$"):
        with_changes(Outer(), {"inner": {"widht": 2}}, where="f")
    with pytest.raises(ValueError, match=r"^f: unknown options 'a', 'b'; "):
        with_changes(Outer(), {"a": 1, "b": 2}, where="f")
    with pytest.raises(ValueError, match="derived"):  # init=False fields are not options
        with_changes(Outer(), {"derived": 1}, where="f")


def test_post_init_checks_run_again_and_no_change_returns_the_same_object():
    base = Outer()
    with pytest.raises(ValueError, match=r"Outer.count=-1: must be an integer >= 0"):
        with_changes(base, {"count": -1}, where="f")
    with pytest.raises(ValueError, match=r"Inner.width=0: must be an integer >= 1"):
        with_changes(base, {"inner": {"width": 0}}, where="f")
    assert with_changes(base, {}, where="f") is base


def test_a_non_dataclass_is_a_bug_of_the_caller():
    with pytest.raises(TypeError, match="f: with_changes needs a dataclass instance, got type"):
        with_changes(Outer, {"count": 1}, where="f")
    with pytest.raises(TypeError, match="got dict"):
        with_changes({"count": 1}, {"count": 2}, where="f")
