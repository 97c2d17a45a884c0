"""The file under foxglove-sdk's MCAP writer, so that a failed write stops the run.

foxglove-sdk (0.30) reports a write that failed (a full disk) by logging
``error logging message: McapError(Io(...))`` once per message and carrying on;
the run would believe it recorded what it did not. Here the writer gets a
file object of ours instead of a path (``foxglove.open_mcap`` takes any object
with ``write``, ``seek`` and ``flush``): the first :class:`OSError` is kept,
later writes are dropped (so the SDK has nothing to log), and
:meth:`CheckedMcap.check` raises :class:`~sawyer_trace.errors.WriteFailed`
naming the file (``run.mcap: no space left on device``). The bytes are the same
as with a path: the SDK only ever asks the object for its position
(``seek(0, SEEK_CUR)``) and writes in order.

Every writer still open when the interpreter exits is closed by an ``atexit``
hook, before Python finalises its modules: the SDK's writer finishes its file
when it is dropped, and doing that during finalisation makes pyo3 panic.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
from pathlib import Path

import foxglove

from sawyer_trace.errors import WriteFailed

_OPEN: dict[int, CheckedMcap] = {}


class CheckedSink:
    """A binary file for foxglove-sdk's writer that keeps the first write error instead of raising it.

    Position and size are tracked here (the writer seeks back to fill in each chunk's header), so
    after a failure the writer still sees a consistent file while nothing more reaches the disk.
    """

    def __init__(self, path: str | os.PathLike):
        self._file: io.BufferedWriter | None = open(path, "wb")  # noqa: SIM115 - closed in close()
        self.position = 0
        self.size = 0
        self.error: OSError | None = None

    def _fail(self, error: OSError) -> None:
        if self.error is None:
            self.error = error

    def write(self, data) -> int:
        count = len(data)
        if self.error is None and self._file is not None:
            try:
                self._file.write(data)
            except OSError as error:
                self._fail(error)
        self.position += count
        self.size = max(self.size, self.position)
        return count

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self.position, os.SEEK_END: self.size}[whence]
        target = base + offset
        if target != self.position and self.error is None and self._file is not None:
            try:
                self._file.seek(target)
            except OSError as error:
                self._fail(error)
        self.position = target
        return target

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        if self.error is None and self._file is not None:
            try:
                self._file.flush()
            except OSError as error:
                self._fail(error)

    def close(self) -> None:
        file, self._file = self._file, None
        if file is None:
            return
        try:
            file.close()  # flushes what is buffered: the last chance for a full disk to show
        except OSError as error:
            self._fail(error)
            with contextlib.suppress(OSError):
                file.close()


class CheckedMcap:
    """An open foxglove-sdk MCAP writer (``.writer``) over a :class:`CheckedSink` writing ``tmp``;
    errors are reported against ``destination``."""

    def __init__(self, tmp: str | os.PathLike, destination: str | os.PathLike, **options):
        self.destination = Path(destination)
        self.sink = CheckedSink(tmp)
        try:
            self.writer = foxglove.open_mcap(self.sink, **options)
        except BaseException:
            self.sink.close()
            raise
        _OPEN[id(self)] = self

    def check(self) -> None:
        """Raise :class:`WriteFailed` when a write into the file failed."""
        error = self.sink.error
        if error is not None:
            raise WriteFailed.from_os_error(self.destination, error)

    def close(self) -> None:
        """Finish the file (summary and index) and close it; raises :class:`WriteFailed` when any
        write failed. Safe to call twice."""
        if _OPEN.pop(id(self), None) is None:
            return
        try:
            self.writer.close()
        finally:
            self.sink.close()
        self.check()


@atexit.register
def _close_at_exit() -> None:
    for handle in list(_OPEN.values()):
        with contextlib.suppress(Exception):
            handle.close()
