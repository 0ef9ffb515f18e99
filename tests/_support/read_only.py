"""Run a command with one directory read-only, for tests of unwritable outputs.

A process running as root ignores permission bits (``chmod 555`` does not stop it), so as root the
directory is bind-mounted read-only in a private mount namespace (``unshare -m``), where writing fails as it
does for any user; otherwise ``chmod 555`` suffices. The test is skipped only when neither is possible.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

__all__ = ["run_with_read_only", "cli_command"]

ROOT = Path(__file__).resolve().parents[2]  # the repository: asp_gym, experts, agents importable from it
_MOUNT = 'mount --bind "$0" "$0" && mount -o remount,ro,bind "$0" && exec "$@"'


def cli_command(register: str, *argv: str) -> list[str]:
    """The ``asp-gym`` command line ``argv`` with only the subcommands of ``register`` (e.g.
    ``"experts.minari_cli"``), run by :func:`asp_gym.cli.run` as the full command runs them (same messages
    and exit statuses), without importing the other layers (torch takes most of a full start-up)."""
    code = ("import argparse, sys, importlib; from asp_gym.cli import run; "
            "p = argparse.ArgumentParser(prog='asp-gym'); s = p.add_subparsers(dest='command'); "
            f"importlib.import_module({register!r}).register(s); sys.exit(run(p, sys.argv[1:]))")
    return [sys.executable, "-c", code, *argv]


def run_with_read_only(directory: Path, command: list[str], env: dict[str, str] | None = None,
                       timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run ``command`` with ``directory`` read-only; returns the finished process (text output).

    :param directory: an existing directory to make read-only for the command.
    :param command: the program and its arguments (e.g. from :func:`cli_command`).
    :param env: extra environment variables.
    :param timeout: seconds before the command is killed.
    """
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    if os.geteuid() != 0:
        directory.chmod(0o555)
        try:
            return subprocess.run(command, capture_output=True, text=True, env=full_env, cwd=ROOT,
                                  timeout=timeout)
        finally:
            directory.chmod(0o755)
    unshare = shutil.which("unshare")
    if unshare is None or subprocess.run([unshare, "-m", "true"], capture_output=True).returncode != 0:
        pytest.skip("running as root without unshare -m: cannot make a directory read-only")
    return subprocess.run([unshare, "-m", "sh", "-c", _MOUNT, str(directory), *command], capture_output=True,
                          text=True, env=full_env, cwd=ROOT, timeout=timeout)
