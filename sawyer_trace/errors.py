"""Errors a user can fix. The CLI prints them as one line and exits with status 2.

A bug is a traceback; a user error is a :class:`UserError`: it names the file,
the field (when there is one) and what would be valid.
"""

from __future__ import annotations

import errno as _errno
import xml.etree.ElementTree as ET
from os import PathLike
from pathlib import Path
from typing import Literal, overload

_MAX_PROBLEM = 400  # characters: a message quoting a 5000-character value stays one readable line


def _shorten(text: str, limit: int) -> str:
    """``text`` cut in the middle to at most ``limit`` characters (``...`` marks the cut)."""
    if len(text) <= limit:
        return text
    keep = (limit - 5) // 2
    return f"{text[:keep]} ... {text[-keep:]}"


class UserError(Exception):
    """Bad input: a missing or malformed file, an invalid scenario value, an unreachable target.

    ``str(error)`` is the whole message, one line: ``FILE: FIELD: PROBLEM``
    (file and field left out where they do not apply).
    """

    def __init__(self, message: str, *, file: str | PathLike | None = None, field: str | None = None):
        self.file = None if file is None else _shorten(str(file), 240)
        self.field = field
        self.problem = _shorten(" ".join(str(message).split()), _MAX_PROBLEM)
        parts = [p for p in (self.file, self.field, self.problem) if p]
        super().__init__(": ".join(parts))

    def __reduce__(self):  # survives a process boundary (a sweep worker, the recording process)
        return _user_error, (type(self), self.problem, self.file, self.field)


def _user_error(cls, problem: str, file: str | None, field: str | None) -> UserError:
    """A UserError (or subclass) rebuilt from its parts, as pickle does."""
    error = Exception.__new__(cls)
    UserError.__init__(error, problem, file=file, field=field)
    return error


class RunFailed(Exception):
    """A run that started but could not finish (diverged, supervisor timeout). Exit status 1."""


class WriteFailed(RunFailed):
    """An output file could not be written (disk full, I/O error, quota). Exit status 1.

    ``str(error)`` is one line, ``FILE: CAUSE`` (``run.mcap: no space left on device``);
    ``errno`` is the operating system's error number when there is one.
    """

    def __init__(self, file: str | PathLike, cause: str, *, errno: int | None = None):
        self.file = str(file)
        self.cause = " ".join(str(cause).split())
        self.errno = errno
        super().__init__(f"{self.file}: {self.cause}")

    def __reduce__(self):
        return type(self), (self.file, self.cause), {"errno": self.errno}

    @classmethod
    def from_os_error(cls, file: str | PathLike, error: OSError) -> WriteFailed:
        """From an :class:`OSError`: its message (``strerror``, lower case) as the cause."""
        return cls(file, describe_os_error(error), errno=error.errno)


def describe_os_error(error: OSError) -> str:
    """``No space left on device`` -> ``no space left on device``; the text of an OSError without its
    errno number and file name, first letter lower case."""
    text = error.strerror or str(error) or type(error).__name__
    text = " ".join(str(text).split())
    return text[:1].lower() + text[1:]


#: errno values that mean the destination itself is wrong (bad --out), not that writing it failed.
_PLACE_ERRNOS = frozenset(getattr(_errno, name) for name in ("EACCES", "EPERM", "EROFS", "ENOTDIR", "EISDIR",
                                                           "ENAMETOOLONG", "ELOOP", "EEXIST")
                          if hasattr(_errno, name))


def output_error(file: str | PathLike, error: OSError) -> Exception:
    """The error to raise for ``error`` while creating or writing ``file``: a :class:`UserError`
    (exit 2) when the place cannot be written at all (no permission, read-only, a file in the
    way), else a :class:`WriteFailed` (exit 1: disk full, I/O error, quota)."""
    if error.errno in _PLACE_ERRNOS:
        return UserError(f"cannot write here: {describe_os_error(error)}", file=file)
    return WriteFailed.from_os_error(file, error)


@overload
def read_input(path: str | PathLike, kind: str, *, field: str | None = None, text: Literal[True] = True) -> str: ...


@overload
def read_input(path: str | PathLike, kind: str, *, field: str | None = None, text: Literal[False]) -> bytes: ...


@overload
def read_input(path: str | PathLike, kind: str, *, field: str | None = None, text: bool = True) -> str | bytes: ...


def read_input(path: str | PathLike, kind: str, *, field: str | None = None, text: bool = True) -> str | bytes:
    """Read a user's input file whole (UTF-8 text, a BOM allowed, or bytes with ``text=False``).

    A missing file, a folder, an unreadable file or (for text) one that is not UTF-8 is a one-line
    :class:`UserError` naming the file, ``field`` and ``kind`` (e.g. "URDF", "scenario", "CSV", "image").
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{kind} file not found", file=path, field=field) from None
    except IsADirectoryError:
        raise UserError(f"is a folder, expected a {kind} file", file=path, field=field) from None
    except OSError as error:
        raise UserError(f"cannot read: {error.strerror}", file=path, field=field) from None
    if not text:
        return raw
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise UserError(f"not a text file (expected {kind})", file=path, field=field) from None


def read_xml(path: str | PathLike, kind: str, *, root: str | None = None,
             name: str | None = None) -> tuple[str, ET.Element]:
    """A user's XML file (a URDF, an MJCF) as its text and parsed root element, read by :func:`read_input`.

    Malformed XML is a one-line :class:`UserError`; with ``root``, so is a root element of another tag
    ("not NAME: the root element is <x>, expected <ROOT>", ``name`` naming the format, e.g. "a URDF").
    """
    path = Path(path)
    text = read_input(path, kind)
    try:
        element = ET.fromstring(text)
    except ET.ParseError as error:
        raise UserError(f"malformed XML: {error}", file=path) from None
    if root is not None and element.tag != root:
        raise UserError(f"not {name}: the root element is <{element.tag}>, expected <{root}>", file=path)
    return text, element
