"""Atomic file output: a killed run leaves either the old file, a complete new one, or nothing.

Everything is written to a temporary file in the destination folder and moved
into place with :func:`os.replace`, which is atomic on POSIX and Windows.

Temporary files are named ``.NAME.sawyer-trace-PID-XXXXXXXX.part`` (``NAME`` the
destination's name, ``PID`` the writing process). A run that is killed outright
(``kill -9``, a power cut) cannot remove its own; :func:`remove_stale_temporaries`
removes those of processes that no longer run, and the runner calls it before it
writes into a folder.

A write that fails because the file system is full (or an I/O error, a quota)
raises :class:`~sawyer_trace.errors.WriteFailed` naming the destination
(``run.mcap: no space left on device``, exit status 1) after the temporary file
is removed; a destination that cannot be written at all (no permission, a file in
the way of a folder) is a :class:`~sawyer_trace.errors.UserError` (exit status 2).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from sawyer_trace.errors import UserError, WriteFailed, output_error

#: Marks a temporary file as this package's: ``.NAME`` + this + ``PID-XXXXXXXX.part``.
TEMP_MARK = ".sawyer-trace-"
TEMP_SUFFIX = ".part"
_TEMP_NAME = re.compile(r"^\.(?P<name>.+)" + re.escape(TEMP_MARK) + r"(?P<pid>\d+)-[A-Za-z0-9_]+"
                        + re.escape(TEMP_SUFFIX) + "$")

#: errno values of a write that failed part-way (the destination itself was fine).
WRITE_ERRNOS = frozenset(getattr(errno, name) for name in ("ENOSPC", "EDQUOT", "EFBIG", "EIO", "ENOMEM")
                         if hasattr(errno, name))


def prepare_folder(folder: str | os.PathLike) -> Path:
    """Create ``folder`` (and its parents); a file in the way or no permission is a one-line UserError,
    a full file system a WriteFailed."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UserError("exists and is not a folder", file=folder) from None
    except OSError as error:
        raise output_error(folder, error) from None
    if not os.access(folder, os.W_OK):
        raise UserError("folder is not writable", file=folder)
    return folder


def temporary_prefix(destination: Path) -> str:
    """The start of the temporary file names for ``destination`` written by this process."""
    return f".{destination.name}{TEMP_MARK}{os.getpid()}-"


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    except OSError:
        return False
    return True


def stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """This package's temporary files in ``folder`` whose writing process no longer runs (sorted)."""
    folder = Path(folder)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    stale = []
    for entry in entries:
        match = _TEMP_NAME.match(entry.name)
        if match and entry.is_file(follow_symlinks=False) and not _process_alive(int(match["pid"])):
            stale.append(Path(entry.path))
    return sorted(stale)


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files earlier, killed runs left in ``folder``; returns those removed.

    Only files named as this module names them and written by a process that is gone are
    touched: a run still writing into the same folder keeps its own.
    """
    removed = []
    for path in stale_temporaries(folder):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path)
    return removed


def is_write_error(error: BaseException) -> bool:
    """True for an OSError of a write that failed part-way (disk full, quota, I/O error)."""
    return isinstance(error, OSError) and error.errno in WRITE_ERRNOS


@contextlib.contextmanager
def atomic_path(destination: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``destination``; on success move it there, on error remove it.

    A destination that cannot be written (a folder in its place, no permission) is a UserError;
    a write into the temporary file that fails for lack of space (or an I/O error) is re-raised
    as a WriteFailed naming ``destination``.
    """
    destination = Path(destination)
    if destination.is_dir():
        raise UserError("is a folder, expected a file name", file=destination)
    prepare_folder(destination.parent)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=temporary_prefix(destination), suffix=TEMP_SUFFIX,
                                        dir=destination.parent)
    except OSError as error:
        raise output_error(destination, error) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; the result should be an ordinary file
        yield tmp
        os.replace(tmp, destination)
    except OSError as error:
        if not is_write_error(error):
            raise
        raise WriteFailed.from_os_error(destination, error) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


@contextlib.contextmanager
def atomic_open(destination: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """``open`` that writes ``destination`` atomically (text ``"w"`` or binary ``"wb"``)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open supports 'w' and 'wb', not {mode!r}")
    with atomic_path(destination) as tmp:
        with open(tmp, mode, **kwargs) as handle:
            yield handle
