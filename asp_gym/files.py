"""Checked file input and output: bounded reads that name the file, output paths checked before any
work, and atomic writes.

* :func:`read_text_file` reads a UTF-8 input file after checking that it exists, is a file and is not
  larger than a limit (so a huge file is refused before it is read, let alone parsed);
* :func:`check_output_file` checks, before the expensive work that produces it, that a file can be
  written at a path (not a directory, parent creatable, writable, optional suffix);
* :func:`atomic_write` writes through a temporary file in the same directory and ``os.replace``-s it, so
  a reader sees the old file or the new one, never a torn one, and a failure leaves no stray file.

Every failure raises :class:`~asp_gym.errors.InputFileError` or :class:`~asp_gym.errors.OutputPathError`
with a one-line message naming the path and the fix.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from asp_gym.errors import InputFileError, OutputPathError

__all__ = ["read_text_file", "check_output_file", "check_output_dir", "atomic_write", "atomic_path"]


def read_text_file(path: str | os.PathLike, what: str, max_bytes: int) -> str:
    """The text of the UTF-8 file ``path``.

    :param path: the input file.
    :param what: what the file should be, for messages (e.g. ``"an assembly JSON file"``).
    :param max_bytes: refuse larger files (before reading them).
    :raises InputFileError: when the file does not exist, is a directory, is larger than ``max_bytes``,
        cannot be read or is not UTF-8 (the message names the file).
    """
    p = Path(os.fspath(path))
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputFileError(f"{p}: no such file; expected {what}") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read ({exc.strerror or exc}); expected {what}") from None
    if p.is_dir():
        raise InputFileError(f"{p}: is a directory; expected {what}")
    if st.st_size > max_bytes:
        raise InputFileError(f"{p}: {st.st_size:,} bytes is larger than the {max_bytes:,}-byte limit for {what}; "
                             "is this the right file?")
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)  # the file may have grown since stat()
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read ({exc.strerror or exc}); expected {what}") from None
    if len(data) > max_bytes:
        raise InputFileError(f"{p}: larger than the {max_bytes:,}-byte limit for {what}; is this the right file?")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{p}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                             f"expected {what}") from None


def _nearest_existing(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(".")


def check_output_file(path: str | os.PathLike, what: str = "output file", *,
                      suffixes: Iterable[str] | None = None) -> Path:
    """Check, before any expensive work, that a file can be written at ``path`` (nothing is created).

    :param path: the output file.
    :param what: what the file is, for messages (e.g. ``"checkpoint"``).
    :param suffixes: allowed file name endings (e.g. ``(".png", ".gif")``, compared case-insensitively);
        None allows any.
    :returns: ``path`` as a :class:`~pathlib.Path` (``~`` expanded).
    :raises OutputPathError: when ``path`` is an existing directory, has a wrong suffix, an existing
        ancestor is not a directory, or the file or the directory it goes into is not writable.
    """
    p = Path(os.fspath(path)).expanduser()
    allowed = None if suffixes is None else tuple(s.lower() for s in suffixes)
    if allowed is not None and p.suffix.lower() not in allowed:
        raise OutputPathError(f"{p}: the {what} must end in {' or '.join(allowed)}")
    if p.is_dir():
        example = p / ("model.pt" if what == "checkpoint" else "out" + (allowed[0] if allowed else ""))
        raise OutputPathError(f"{p}: is a directory; give the {what} a file name, e.g. {example}")
    ancestor = _nearest_existing(p)
    if not ancestor.is_dir():
        raise OutputPathError(f"{p}: cannot create the {what}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{p}: cannot create the {what}: directory {ancestor} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{p}: the existing {what} is not writable")
    return p


def check_output_dir(path: str | os.PathLike, what: str = "output directory") -> Path:
    """Check, before any expensive work, that ``path`` is or can become a writable directory.

    :raises OutputPathError: when ``path`` is a file, an existing ancestor is not a directory, or the
        directory is not writable.
    """
    p = Path(os.fspath(path)).expanduser()
    if p.exists():
        if not p.is_dir():
            raise OutputPathError(f"{p}: is a file; the {what} must be a directory (choose another path)")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputPathError(f"{p}: the {what} is not writable")
        return p
    ancestor = _nearest_existing(p)
    if not ancestor.is_dir():
        raise OutputPathError(f"{p}: cannot create the {what}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{p}: cannot create the {what}: directory {ancestor} is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, mode: int = 0o644) -> Iterator[Path]:
    """A temporary path in ``path``'s directory (created if missing) to write to; on a clean exit it
    replaces ``path`` (``os.replace``, atomic), on an exception it is removed and ``path`` is untouched.

    :param mode: permission bits of the result (``mkstemp`` creates files readable only by the owner).
    """
    p = Path(os.fspath(path))
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path: str | os.PathLike, data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`); ``fsync`` flushes it to disk first."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
    return Path(os.fspath(path))
