"""Fuzzing assembly JSON (issue 10): a valid spelling always parses to the same assembly; any corruption
either still is a valid assembly or raises InvalidAssemblyError, one line -- never another exception."""

from __future__ import annotations

import argparse
import io

from fuzz_strategies import corrupted_assembly_json, fuzz_settings, valid_assembly_json
from hypothesis import given

from asp_gym import Assembly, InvalidAssemblyError
from asp_gym.cli import register, run
from asp_gym.errors import EXIT_INPUT


@fuzz_settings(1.0)
@given(valid_assembly_json())
def test_every_valid_spelling_parses_to_the_assembly(case):
    assembly, text = case
    assert Assembly.from_json(text) == assembly
    assert Assembly.from_json(text.encode("utf-8")) == assembly


@fuzz_settings(2.0)
@given(corrupted_assembly_json())
def test_corrupted_json_is_valid_or_one_invalid_assembly_error(text):
    try:
        a = Assembly.from_json(text)
    except InvalidAssemblyError as exc:
        message = str(exc)
        assert message and "\n" not in message and len(message) < 600, message
    else:  # the edit left a valid assembly: it round-trips like any other
        assert Assembly.from_json(a.to_json()) == a


@fuzz_settings(0.3)
@given(corrupted_assembly_json())
def test_the_check_command_reports_corrupt_files_in_one_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("json") / "a.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    try:
        Assembly.from_file(path)
    except InvalidAssemblyError:
        parser = argparse.ArgumentParser(prog="asp-gym")
        register(parser.add_subparsers(dest="command", required=True))
        err = io.StringIO()
        assert run(parser, ["check", str(path)], stderr=err) == EXIT_INPUT
        line = err.getvalue()
        assert line.count("\n") == 1 and line.startswith(f"asp-gym check: error: {path}: ")
