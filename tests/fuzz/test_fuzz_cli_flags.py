"""Fuzzing the numeric flags of every ``asp-gym`` command (issue 19): NaN, infinities, huge counts, negative
and fractional numbers, words -- each is a usage error (exit 2) or accepted, never an internal error
(exit 1) or a traceback. Not a number, not finite, or a fraction for an integer flag is always exit 2.

No example does expensive work: the input files do not exist, so a command that accepts the value stops
at its first read (exit 3-5); the commands without an input (``sample``, ``env-demo``, ``generate``,
``demo``, ``export-minari``, which writes) are left out.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math

import pytest
from fuzz_strategies import HOSTILE_FLAG_TEXTS, fuzz_settings, hostile_flag_text
from hypothesis import given
from hypothesis import strategies as st

from agents import cli

_SKIP = {"sample", "env-demo", "generate", "demo", "export-minari"}


def _numeric_flags() -> list[tuple[tuple[str, ...], int, str, str]]:
    """``(command words, number of positionals, flag, "int" | "float")`` of every numeric flag."""
    out = []

    def walk(parser: argparse.ArgumentParser, words: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, (*words, name))
                return
        if not words or words[-1] in _SKIP:
            return
        npos = sum(1 for a in parser._actions if not a.option_strings and a.nargs != "*")
        for a in parser._actions:
            kind = getattr(a.type, "__name__", "")
            if a.option_strings and kind in ("int", "float"):
                out.append((words, npos, a.option_strings[0], kind))

    walk(cli.build_parser(), ())
    return out


FLAGS = _numeric_flags()
_REQUIRED = {("rl", "evaluate"): ["--dataset", "missing-dataset"]}


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code
    return int(code or 0), err.getvalue()


def _refused_for_sure(text: str, kind: str) -> bool:
    if text.strip().lower() in ("none", "null"):
        return False  # None, for the optional flags
    try:
        value = float(text)
    except ValueError:
        return True  # not a number at all
    if not math.isfinite(value):
        return True
    return kind == "int" and not text.lstrip("-").isdigit()


def test_every_command_with_an_input_has_its_numeric_flags_fuzzed():
    commands = {" ".join(w) for w, *_ in FLAGS}
    assert {"train", "plan", "evaluate", "rl train", "rl evaluate", "feasibility fit", "feasibility score",
            "render", "explain"} <= commands
    flags = {(" ".join(w), f) for w, _, f, _ in FLAGS}
    assert {("rl train", "--n-steps"), ("rl train", "--buffer-size"), ("feasibility fit", "--flow-hidden"),
            ("rl evaluate", "--time-budget-ms"), ("plan", "--time-budget-s")} <= flags


@fuzz_settings(2.0)
@given(data=st.data())
def test_numeric_flags_give_a_usage_error_or_are_accepted_never_an_internal_error(tmp_path_factory, data):
    words, npos, flag, kind = data.draw(st.sampled_from(FLAGS), label="flag")
    text = data.draw(hostile_flag_text, label="value")
    tmp = tmp_path_factory.mktemp("cli")
    positionals = [str(tmp / f"missing-{i}") for i in range(npos)]
    out = ["--out", str(tmp / "out.pt")] if words in (("train",), ("rl", "train"), ("feasibility", "fit")) else []
    code, err = _run([*words, *positionals, *_REQUIRED.get(words, []), *out, f"{flag}={text}"])
    assert code != 1 and "Traceback" not in err and "internal error" not in err, (words, flag, text, err)
    if _refused_for_sure(text, kind):
        assert code == 2, (words, flag, text, code, err)
    if code != 2:  # accepted: it stopped at the missing input, with one line
        assert code in (3, 4, 5) and err.count("\n") == 1, (words, flag, text, code, err)


@pytest.mark.parametrize("text", HOSTILE_FLAG_TEXTS)
def test_every_hostile_text_on_a_float_and_an_int_flag(tmp_path, text):
    """The fixed list on two flags whatever the fuzz profile draws."""
    for argv in (["rl", "evaluate", str(tmp_path / "p.pt"), "--dataset", str(tmp_path), f"--time-budget-ms={text}"],
                 ["train", str(tmp_path / "d"), "--out", str(tmp_path / "m.pt"), f"--hidden-channels={text}"]):
        code, err = _run(argv)
        assert code != 1 and "Traceback" not in err, (argv, err)
        if _refused_for_sure(text, "float" if "--time" in argv[-1] else "int"):
            assert code == 2, (argv, code, err)


@pytest.mark.parametrize(("words", "npos", "flag", "kind"), FLAGS, ids=[f"{' '.join(w)} {f}" for w, _, f, _ in FLAGS])
def test_every_numeric_flag_refuses_nan_or_a_fraction_up_front(tmp_path, words, npos, flag, kind):
    """Each flag once, whatever the profile draws: NaN (a float flag) or 1.5 (an int flag) is exit 2, before
    the (missing) input is read."""
    text = "nan" if kind == "float" else "1.5"
    argv = [*words, *[str(tmp_path / f"missing-{i}") for i in range(npos)], *_REQUIRED.get(words, []), f"{flag}={text}"]
    code, err = _run(argv)
    assert code == 2 and "Traceback" not in err, (argv, code, err)
