"""Reading an episode bag: the messages of chosen topics, decoded with the bag's own types.

An episode bag is a folder with ``metadata.yaml`` (:mod:`.recording`), read with ``rosbags``
alone (no ROS install). Replay, counterfactual replay, the report's traces and the videos
all read bags through :func:`read_messages`; :class:`BagError` names what a bag lacks.
"""
from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import EvalError

__all__ = ["BagError", "BagMessages", "read_messages", "stamp_ns"]


class BagError(EvalError):
    """A bag that is not there, is not an episode bag, lacks a topic asked for, or cannot be read."""


@dataclass(frozen=True)
class BagMessages:
    counts: dict[str, int]  # messages per topic, every topic of the bag
    messages: list[tuple[str, Any]]  # (topic, decoded message) of the topics asked for, in the bag's order


def stamp_ns(header: Any) -> int:
    """A ``std_msgs/Header``'s stamp [ns]."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Decoder:
    """Deserialises with the bag's types. The sim's JointState writer aligns the empty effort
    sequence to 8 (``forgeplus_sim.transport.cdr``): 4 bytes more than ``rosbags`` accepts
    after a message, so such a type is read again without that length check."""

    def __init__(self, reader: Any) -> None:
        self.reader = reader
        self.lenient: set[str] = set()

    def __call__(self, raw: bytes, msgtype: str) -> Any:
        from rosbags.highlevel import AnyReaderError

        if msgtype not in self.lenient:
            try:
                return self.reader.deserialize(raw, msgtype)
            except AnyReaderError as err:
                if "size mismatch" not in str(err):
                    raise
                self.lenient.add(msgtype)
        store = self.reader.typestore
        msgdef = store.get_msgdef(msgtype)
        read = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
        return read(raw[4:], 0, msgdef.cls, store)[0]


def read_messages(bag: Path, topics: Collection[str], required: Sequence[str] = ()) -> BagMessages:
    """Every message of ``topics`` in ``bag``; a :class:`BagError` if the bag is missing, is not
    an episode bag (naming the bags under it), has no message on one of ``required``, or cannot
    be read."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"no such bag: {bag}")
    if not (bag / "metadata.yaml").is_file():
        inside = sorted(str(p.parent) for p in bag.rglob("metadata.yaml"))[:5]
        raise BagError(f"{bag} is not an episode bag (no metadata.yaml)" +
                       (f"; bags under it: {', '.join(inside)}" if inside else ""))
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            missing = [t for t in required if not counts.get(t)]
            if missing:
                raise BagError(f"bag {bag} has no {', '.join(missing)} messages (it has: "
                               f"{', '.join(f'{t} x{n}' for t, n in sorted(counts.items())) or 'nothing'})")
            decode = _Decoder(reader)
            wanted = [c for c in reader.connections if c.topic in topics]
            messages = [(conn.topic, decode(data, conn.msgtype)) for conn, _, data in reader.messages(connections=wanted)]
    except AnyReaderError as err:
        raise BagError(f"bag {bag} cannot be read: {err}") from err
    return BagMessages(counts, messages)
