"""Checked file input and output: bounded reads that name the file, output paths checked before any
work, and atomic writes.

* :func:`read_text_file` reads a UTF-8 input file after checking that it exists, is a file and is not
  larger than a limit (so a huge file is refused before it is read, let alone parsed);
* :func:`check_output_file` and :func:`check_output_dir` check, before the expensive work that produces
  an output, that it can be written at a path (not a directory, or not a file; parent creatable; writable;
  optional suffix; a file path must not end in ``/``) and that it does not destroy an input: an output
  equal to an input file, or inside an input directory (such as the dataset a command reads), is refused.
  Paths are compared after resolving ``~``, relative parts and symlinks. Every command and API that
  writes goes through these two, so this is the one rule for outputs;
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


def _resolved(path: Path) -> Path:
    """``path`` absolute, with symlinks and ``..`` resolved as far as it exists."""
    try:
        return path.resolve(strict=False)
    except (OSError, RuntimeError):  # a symlink loop: compare the plain absolute path
        return Path(os.path.abspath(path))


def _check_not_an_input(p: Path, what: str, inputs: Iterable[str | os.PathLike | None]) -> None:
    """Refuse an output ``p`` that is one of ``inputs`` (a file, or the same file through another name) or
    lies inside one of them that is a directory; None entries are skipped."""
    out = _resolved(p)
    for item in inputs:
        if item is None:
            continue
        q = Path(os.fspath(item)).expanduser()
        src = _resolved(q)
        same = out == src
        if not same and p.exists() and q.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(p, q)  # a hard link, or a case-insensitive file system
        if same and not src.is_dir():
            raise OutputPathError(f"{p}: the {what} would overwrite the input {q}; write it to another path")
        if src.is_dir() and (same or out.is_relative_to(src)):
            raise OutputPathError(f"{p}: the {what} would be written inside the input directory {q} and could "
                                  f"damage it; write it to a path outside {q}")


def _example_file(p: Path, what: str, allowed: tuple[str, ...] | None) -> Path:
    return p / ("model.pt" if what == "checkpoint" else "out" + (allowed[0] if allowed else ""))


def check_output_file(path: str | os.PathLike, what: str = "output file", *,
                      suffixes: Iterable[str] | None = None,
                      inputs: Iterable[str | os.PathLike | None] = ()) -> Path:
    """Check, before any expensive work, that a file can be written at ``path`` (nothing is created).

    :param path: the output file.
    :param what: what the file is, for messages (e.g. ``"checkpoint"``).
    :param suffixes: allowed file name endings (e.g. ``(".png", ".gif")``, compared case-insensitively);
        None allows any.
    :param inputs: the files and directories the producing command reads (e.g. its dataset directory and
        a checkpoint it starts from; None entries are skipped): the output must not be one of the files,
        nor lie inside one of the directories.
    :returns: ``path`` as a :class:`~pathlib.Path` (``~`` expanded).
    :raises OutputPathError: when ``path`` ends in a path separator (it names a directory, not a file), is
        an existing directory, has a wrong suffix, is an input or lies inside an input directory, an
        existing ancestor is not a directory, or the file or the directory it goes into is not writable.
    """
    raw = os.fspath(path)
    p = Path(raw).expanduser()
    allowed = None if suffixes is None else tuple(s.lower() for s in suffixes)
    if isinstance(raw, str) and raw.endswith(tuple(s for s in (os.sep, os.altsep) if s)):
        raise OutputPathError(f"{raw}: ends in {raw[-1]!r}, so it names a directory; give the {what} a file "
                              f"name, e.g. {_example_file(p, what, allowed)}")
    if allowed is not None and p.suffix.lower() not in allowed:
        raise OutputPathError(f"{p}: the {what} must end in {' or '.join(allowed)}")
    if p.is_dir():
        raise OutputPathError(f"{p}: is a directory; give the {what} a file name, e.g. "
                              f"{_example_file(p, what, allowed)}")
    _check_not_an_input(p, what, inputs)
    ancestor = _nearest_existing(p)
    if not ancestor.is_dir():
        raise OutputPathError(f"{p}: cannot create the {what}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputPathError(f"{p}: cannot create the {what}: directory {ancestor} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{p}: the existing {what} is not writable")
    return p


def check_output_dir(path: str | os.PathLike, what: str = "output directory", *,
                     inputs: Iterable[str | os.PathLike | None] = ()) -> Path:
    """Check, before any expensive work, that ``path`` is or can become a writable directory.

    :param path: the output directory.
    :param what: what the directory is, for messages (e.g. ``"card directory"``).
    :param inputs: the files and directories the producing command reads (None entries are skipped): the
        output directory must not be one of them, nor lie inside one of the directories.
    :returns: ``path`` as a :class:`~pathlib.Path` (``~`` expanded).
    :raises OutputPathError: when ``path`` is a file, is an input or lies inside an input directory, an
        existing ancestor is not a directory, or the directory is not writable.
    """
    p = Path(os.fspath(path)).expanduser()
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{p}: is a file; the {what} must be a directory (choose another path)")
    _check_not_an_input(p, what, inputs)
    if p.exists():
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
