"""Writes that leave a result file whole or as it was: a full disk (or a crash) mid-write
leaves no torn line, no half-written file and no temporary file behind."""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = ["append_line", "write_atomic"]


def write_atomic(path: Path, text: str) -> None:
    """``text`` as the whole of ``path``: written beside it (``<name>.tmp``), then moved over
    it; the temporary file is removed if the write fails, and ``path`` keeps what it held. An
    OSError names ``path`` (a buffered write's names no file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8", newline="")  # the text as given (a CSV keeps its \r\n)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, OSError) and err.filename is None:
            raise _naming(err, path) from err
        raise


def append_line(path: Path, line: str) -> None:
    """``line`` (ending in a newline) at the end of ``path``, synced; on a failed write the
    file is cut back to what it held, so the next append starts on a line of its own.
    Unbuffered: nothing is left to be flushed later."""
    data = line.encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        whole = False
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            whole = True
            os.fsync(fd)
        except BaseException as err:
            # a stop (KeyboardInterrupt) once the whole line is written keeps it: a reader may
            # have taken it already (a graph's driver, its verdict); a part line or a failed sync
            # is cut back
            if whole and not isinstance(err, OSError):
                raise
            with contextlib.suppress(OSError):
                os.ftruncate(fd, size)
            if isinstance(err, OSError):
                raise _naming(err, path) from err
            raise
    finally:
        os.close(fd)


def _naming(err: OSError, path: Path) -> OSError:
    """``err`` as raised by ``OSError(errno, strerror, path)``: its subclass, naming ``path``."""
    return OSError(err.errno, err.strerror, str(path))
