"""What a node process's exit code says (:func:`~.node_main.run_node` sets it; no rclpy here).

- ``0``: stopped as asked (SIGINT, SIGTERM);
- ``2`` (:data:`REFUSED_EXIT_CODE`): refused to start (a bad parameter; the reason on stderr);
- ``74`` (:data:`NO_SPACE_EXIT_CODE`, sysexits.h ``EX_IOERR``): a write failed for space
  (``ENOSPC``, ``EDQUOT``);
- ``77`` (:data:`NOT_PERMITTED_EXIT_CODE`, sysexits.h ``EX_NOPERM``): a write failed for
  permission (``EACCES``, ``EROFS``);
- anything else (``1``: an exception, negative: the signal that killed it): a crash.

A node that exits with a storage code did not die of itself: the folder it writes to is full
or not writable, so restarting its graph into the same folder cannot help. It says which
write failed in one line on stderr, its log (:func:`storage_line`), when it still can.
"""
from __future__ import annotations

import errno
import os
import re

__all__ = ["NOT_PERMITTED_EXIT_CODE", "NO_SPACE_EXIT_CODE", "REFUSED_EXIT_CODE", "STORAGE_ERRNOS",
           "STORAGE_EXIT_CODES", "find_storage_error", "parse_storage_line", "storage_exit_code", "storage_line"]

REFUSED_EXIT_CODE = 2
NO_SPACE_EXIT_CODE = 74
NOT_PERMITTED_EXIT_CODE = 77
_NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT})
_NOT_PERMITTED = frozenset({errno.EACCES, errno.EROFS})
STORAGE_ERRNOS = _NO_SPACE | _NOT_PERMITTED
# a storage exit code -> the errno it stands for when the node's own line could not be written
STORAGE_EXIT_CODES = {NO_SPACE_EXIT_CODE: errno.ENOSPC, NOT_PERMITTED_EXIT_CODE: errno.EACCES}
_LINE = re.compile(r"^storage error \(errno (\d+), [^)]*\): (.*)$", re.MULTILINE)


def find_storage_error(err: BaseException) -> OSError | None:
    """The write of ``err`` that failed for space or permission: ``err`` itself, or what it
    was raised from or while handling (a wrapped write, or a clean-up that failed after one);
    None if there is none."""
    seen: set[int] = set()
    todo: list[BaseException | None] = [err]
    while todo:
        e = todo.pop(0)
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in STORAGE_ERRNOS:
            return e
        todo += [e.__cause__, e.__context__]
    return None


def storage_exit_code(err_no: int) -> int:
    """The exit code of a node whose write failed with ``err_no`` (one of :data:`STORAGE_ERRNOS`)."""
    return NO_SPACE_EXIT_CODE if err_no in _NO_SPACE else NOT_PERMITTED_EXIT_CODE


def storage_line(err: OSError) -> str:
    """``storage error (errno 28, No space left on device): /the/file``: what a node prints."""
    name = err.filename
    path = os.fsdecode(name) if isinstance(name, (str, bytes)) else "" if name is None else str(name)
    return f"storage error (errno {err.errno}, {err.strerror or os.strerror(err.errno or 0)}): {path}"


def parse_storage_line(text: str) -> tuple[int, str] | None:
    """The errno and path of the last :func:`storage_line` in ``text`` (a node's log), if any."""
    found = _LINE.findall(text)
    return (int(found[-1][0]), found[-1][1]) if found else None
