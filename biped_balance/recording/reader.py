"""Read a bag back: messages (deserialised with the Jazzy typestore), counts, custom data."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any


def _typestore(typestore: Any) -> Any:
    if typestore is None:
        from rosbags.typesys import Stores, get_typestore

        typestore = get_typestore(Stores.ROS2_JAZZY)
    return typestore


def read_messages(bag: str | Path, topics: Iterable[str] | None = None, *,
                  typestore: Any = None) -> Iterator[tuple[str, int, Any]]:
    """Yield (topic, log time ns, message) of a closed bag in log-time order.

    Args:
        bag: the bag directory.
        topics: absolute topic names to read ('/joint_states'); None: all.
        typestore: rosbags Typestore (default ROS 2 Jazzy).

    Raises:
        rosbags.rosbag2.ReaderError / FileNotFoundError: not a readable bag (a bag whose
            writer died: `recover_bag` first).
    """
    from rosbags.rosbag2 import Reader

    store = _typestore(typestore)
    wanted = None if topics is None else set(topics)
    with Reader(Path(bag)) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            yield conn.topic, stamp_ns, store.deserialize_cdr(raw, conn.msgtype)


def bag_summary(bag: str | Path) -> dict[str, Any]:
    """Topics (name -> (type, count)), message count, duration ns and custom_data of a bag."""
    from rosbags.rosbag2 import Reader

    with Reader(Path(bag)) as reader:
        return {
            'topics': {c.topic: (c.msgtype, c.msgcount) for c in reader.connections},
            'message_count': reader.message_count,
            'duration_ns': reader.duration,
            'custom_data': dict(reader.storage.metadata.custom or {}),
        }
