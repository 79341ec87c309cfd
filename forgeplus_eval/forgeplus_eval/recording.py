"""Episode recordings: one rosbag2 bag (MCAP storage, ``metadata.yaml``) per episode.

The evaluator records every topic of an episode as raw CDR (as it came off the wire),
plus its own private records (the ``F_break`` draw, the verdict) written straight into
the bag under :data:`PRIVATE_TOPIC` and never published. A bag is closed, and its
``metadata.yaml`` written, when its episode ends, and ``episodes.jsonl`` beside the bags
gains a line: a crash of any node loses at most the episode in flight, and every
finished one stays readable by ``rosbags`` and by the ``mcap`` reader with
``mcap-ros2-support``.

A write that fails (a full disk) drops the bag in flight at once, its folder removed and its
space freed, and the error goes on to the node: an episode is in a run's folder whole, or
not at all.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .errors import EvalError
from .files import append_line

__all__ = ["PRIVATE_TOPIC", "INTERFACES_PACKAGE", "EpisodeRecorder", "find_interface_msgs"]

PRIVATE_TOPIC = "/forgeplus/evaluator/private"  # JSON in std_msgs/String, never published
INTERFACES_PACKAGE = "forgeplus_interfaces"


def find_interface_msgs(package: str = INTERFACES_PACKAGE) -> Path | None:
    """The installed ``share/<package>/msg`` folder (AMENT_PREFIX_PATH, then this prefix)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        folder = Path(prefix) / "share" / package / "msg"
        if folder.is_dir():
            return folder
    return None


class EpisodeRecorder:
    """Writes the bags of one run under ``run_dir``: ``<run_dir>/<episode>/`` each."""

    def __init__(self, run_dir: Path, msg_dir: Path | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        folder = msg_dir if msg_dir is not None else find_interface_msgs()
        if folder is not None:
            types: dict[str, Any] = {}
            for path in sorted(Path(folder).glob("*.msg")):
                types.update(get_types_from_msg(path.read_text(), f"{INTERFACES_PACKAGE}/msg/{path.stem}"))
            self.typestore.register(types)
        self._writer: Writer | None = None
        self._episode = ""
        self._connections: dict[str, Any] = {}
        self._counts: dict[str, int] = {}

    @property
    def recording(self) -> bool:
        return self._writer is not None

    def begin(self, episode: str) -> Path:
        """Open the bag of ``episode`` (a folder name, e.g. ``ep_0003``)."""
        if self._writer is not None:
            raise EvalError(f"episode {self._episode!r} is still being recorded; end it first")
        path = self.run_dir / episode
        if path.exists():
            raise EvalError(f"a recording {path} exists already; choose another run directory")
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._episode = episode
        self._connections = {}
        self._counts = {}
        with self._dropped_on_failure():
            self._writer.open()
        return path

    def write_cdr(self, topic: str, msgtype: str, time_ns: int, data: bytes | memoryview) -> None:
        """One message as serialised CDR (what a raw subscription delivers)."""
        writer = self._require()
        conn = self._connections.get(topic)
        if conn is None:
            if msgtype not in self.typestore.fielddefs:
                raise EvalError(f"unknown message type {msgtype!r} for {topic}; is {INTERFACES_PACKAGE} installed?")
            with self._dropped_on_failure():
                conn = writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise EvalError(f"topic {topic} carries {conn.msgtype}, not {msgtype}")
        try:  # per message: no context manager's cost
            writer.write(conn, int(time_ns), bytes(data))
        except OSError as err:
            raise self._drop(err) from err
        self._counts[topic] = self._counts.get(topic, 0) + 1

    def write_message(self, topic: str, msgtype: str, time_ns: int, message: object) -> None:
        """One message as a rosbags message object (serialised here)."""
        self.write_cdr(topic, msgtype, time_ns, self.typestore.serialize_cdr(message, msgtype))

    def write_private(self, time_ns: int, record: dict[str, object]) -> None:
        """An evaluator-only record (F_break draw, verdict): into the bag, never on the graph."""
        string = self.typestore.types["std_msgs/msg/String"]
        self.write_message(PRIVATE_TOPIC, "std_msgs/msg/String", time_ns, string(data=json.dumps(record, sort_keys=True)))

    def end(self, summary: dict[str, object] | None = None) -> Path:
        """Close the episode's bag (metadata.yaml written) and index it in episodes.jsonl."""
        writer = self._require()
        path = self.run_dir / self._episode
        line = {"episode": self._episode, "bag": str(path.relative_to(self.run_dir)), "messages": self._counts,
                **(summary or {})}
        # no episode is being recorded from here on, before the close: a node stopped (SIGINT's
        # KeyboardInterrupt) once its index line is written must not find the bag still open and
        # end it a second time (seen in CI: the evaluator's on-exit finish wrote to a closed bag)
        self._writer = None
        try:
            writer.close()
            append_line(self.run_dir / "episodes.jsonl", json.dumps(line, sort_keys=True) + "\n")
        except OSError as err:
            self._writer = writer  # dropped as any failed write is: closed, its folder removed
            raise self._drop(err) from err
        return path

    @contextlib.contextmanager
    def _dropped_on_failure(self) -> Iterator[None]:
        """An OSError in here (no space, no permission, ...) drops the bag in flight: its file
        closed without its index, its folder removed (the space it held is free again), no
        episode being recorded; the error goes on, naming the bag if it named no file."""
        try:
            yield
        except OSError as err:
            raise self._drop(err) from err

    def _drop(self, err: OSError) -> OSError:
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(Exception):  # its buffer's flush fails too; the file is closed all the same
                writer.abort()
        path = self.run_dir / self._episode
        shutil.rmtree(path, ignore_errors=True)
        # the same error (its OSError subclass too), naming the bag when it named no file (a buffer's failed flush)
        return OSError(err.errno, err.strerror, str(path) if err.filename is None else err.filename)

    def _require(self) -> Writer:
        if self._writer is None:
            raise EvalError("no episode is being recorded; call begin() first")
        return self._writer
