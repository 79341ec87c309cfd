"""Exceptions of forgeplus_eval."""
from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

from forgeplus_sim.errors import ForgeplusError
from forgeplus_sim.transport.exit_codes import STORAGE_EXIT_CODES, find_storage_error, parse_storage_line

__all__ = ["EvalError", "StorageError", "option_errors"]


def option_errors(err: Any) -> EvalError:
    """A pydantic ``ValidationError`` of a command line's request as one EvalError, each problem
    named by its option (``--episodes: Input should be ... (got -3)``)."""
    return EvalError("; ".join(f"--{'-'.join(map(str, e['loc'])).replace('_', '-')}: {e['msg']} (got {e.get('input')!r})"
                               for e in err.errors()))


class EvalError(ForgeplusError):
    """Root of every error raised by forgeplus_eval."""


class StorageError(EvalError):
    """A write of a sweep (the driver's, a worker's or a node's) that failed for space or
    permission: the sweep stops at once, keeping what it committed, and is never retried as a
    node death (a restarted graph would write into the same folder). ``errno``: ENOSPC,
    EDQUOT, EROFS or EACCES; ``path``: the file or folder that could not be written ("" when
    the node that failed could not say); ``result``: what the shard in flight had finished
    (:func:`~.shards.run_shard`'s result, merged all the same), or None."""

    def __init__(self, err_no: int, path: str = "", detail: str = "", result: dict[str, Any] | None = None) -> None:
        self.errno, self.path, self.detail, self.result = err_no, path, detail, result
        super().__init__(f"{self.reason} (errno {err_no}) writing {path or 'a file'}{f' ({detail})' if detail else ''}")

    def __reduce__(self) -> tuple[Any, ...]:  # through a pipe or Ray's object store whole
        return (type(self), (self.errno, self.path, self.detail, self.result))

    @property
    def no_space(self) -> bool:
        return self.errno in (errno.ENOSPC, errno.EDQUOT)

    @property
    def reason(self) -> str:
        """``no space left on device``, ``permission denied`` ..."""
        return os.strerror(self.errno).lower()

    @classmethod
    def from_os_error(cls, err: BaseException, result: dict[str, Any] | None = None) -> StorageError | None:
        """The storage error of ``err`` (an OSError for space or permission, or raised from or
        while handling one), or None if it is no such error."""
        if isinstance(err, StorageError):
            return err
        failed = find_storage_error(err)
        if failed is None or failed.errno is None:
            return None
        name = failed.filename
        path = os.fsdecode(name) if isinstance(name, (str, bytes)) else "" if name is None else str(name)
        return cls(failed.errno, path, "", result)

    @classmethod
    def from_exit_codes(cls, nodes: dict[str, int], log_dir: str | Path,
                        result: dict[str, Any] | None = None) -> StorageError:
        """The storage error of processes that exited with a storage code (``nodes``: name ->
        exit code, e.g. a graph's ``NodeDied.storage``), told by the line each left in
        ``<log_dir>/<name>.log`` when it could write one, else by its exit code."""
        name, code = next(iter(nodes.items()))
        log = Path(log_dir) / f"{name}.log"
        try:
            said = parse_storage_line(log.read_text(errors="replace")[-65536:])
        except OSError:
            said = None
        err_no, path = said if said is not None else (STORAGE_EXIT_CODES[code], "")
        return cls(err_no, path, f"node {name} exited with {code}; its log: {log}", result)

    def stop_line(self, out: Path, command: str) -> str:
        """The one line a sweep stops with: what failed where, and how to continue."""
        folder = Path(out)
        if self.path and not _inside(Path(self.path), folder):  # a write elsewhere (e.g. a temporary folder)
            folder = Path(self.path).parent
        remedy = "free space" if self.no_space else "make it writable"
        return f"sweep: {self.reason} writing {folder} (errno {self.errno}); {remedy}, then: {command}"


def _inside(path: Path, folder: Path) -> bool:
    try:
        return path.resolve().is_relative_to(folder.resolve())
    except OSError:
        return False
