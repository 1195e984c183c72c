"""The rosbag2 bag writer (MCAP storage, ROS 2 Jazzy typestore, rosbags), crash-tolerant."""

from __future__ import annotations

import operator
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import yaml
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9

from biped_balance.recording.mcap_storage import (
    DEFAULT_CHUNK_BYTES,
    ROSBAGS_TESTED,
    Rosbag2Writer,
    check_rosbags_version,
    rosbags_version,
)
from biped_balance.recording.record_block import RecordBlock
from biped_common.messages import TOPIC_BY_NAME, bag_topic_name

#: What others import from here (the MCAP storage, and the rosbags range it is tested on,
#: live in `mcap_storage`).
__all__ = [
    'BAG_VERSION', 'DEFAULT_CHUNK_BYTES', 'LATCHED_TOPICS', 'ROSBAGS_TESTED', 'STATE_CLOSED',
    'STATE_KEY', 'STATE_OPEN', 'BagWriter', 'check_rosbags_version', 'rosbags_version',
]

_U32_MAX = 2**32 - 1

#: yaml.safe_dump's dumper, in C when PyYAML has libyaml (the same text, ~50x faster on
#: the run description's long custom_data string, written at open and at the first write).
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)

#: rosbag2 metadata version written (Jazzy reads 9).
BAG_VERSION: Final[int] = 9


#: Topics recorded latched (transient_local in the ROS graph): played back to late joiners.
LATCHED_TOPICS: Final[frozenset[str]] = frozenset(('balance/state', 'run_info'))

#: custom_data key saying whether the bag was closed cleanly.
STATE_KEY: Final[str] = 'biped_balance.bag_state'
STATE_OPEN: Final[str] = ('open: not closed cleanly (crash or kill); messages up to the last '
                          'flushed chunk are in the .mcap: python -m biped_balance.recording.'
                          'recover BAG rebuilds an indexed bag')
STATE_CLOSED: Final[str] = 'closed'


_INF_TIME: Final = QosTime(sec=2147483647, nsec=4294967295)  # rmw's "infinite" duration

#: QoS offered by a latched publisher (rosbag2 plays transient_local topics latched).
LATCHED_QOS: Final[Qos] = Qos(
    history=QosHistory.KEEP_LAST, depth=1, reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL, deadline=_INF_TIME, lifespan=_INF_TIME,
    liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_INF_TIME,
    avoid_ros_namespace_conventions=False)


def _sequence(value: int) -> int:
    """A message sequence as the MCAP record holds it: an integer modulo 2**32.

    Raises:
        ValueError: not an integer (numpy integers are; bools and floats are not).
    """
    if isinstance(value, bool):
        msg = f'sequence must be an int, got {value!r}'
        raise ValueError(msg)
    try:
        return operator.index(value) % 2**32
    except TypeError:
        msg = f'sequence must be an int, got {value!r}'
        raise ValueError(msg) from None


def _topic_info(name: str, msgtype: str | None) -> tuple[str, str]:
    """(relative name, msgtype) of a topic, the type defaulting to the topic table's."""
    rel = name[1:] if name.startswith('/') and name[1:] in TOPIC_BY_NAME else name
    if msgtype is None:
        spec = TOPIC_BY_NAME.get(rel) or TOPIC_BY_NAME.get('/' + rel)
        if spec is None:
            msg = (f'topic {name!r} is not in the topic table '
                   '(biped_common.messages.TOPICS): give its msgtype')
            raise ValueError(msg)
        msgtype = spec.msgtype
    return rel, msgtype


class BagWriter:
    """Write a rosbag2 bag (MCAP storage, Jazzy message definitions) message by message.

    `open()` creates the directory `path`, the MCAP file `<name>.mcap` and a provisional
    `metadata.yaml` (custom_data `biped_balance.bag_state` = open); `write(topic, message,
    stamp_ns)` appends one message; `close()` writes the MCAP summary and index and the
    final `metadata.yaml` (message counts, `bag_state: closed`). No thread, no clock.

    Crash tolerance: chunks of `chunk_bytes` are flushed as they fill, and schemas and
    channels are written before any chunk, so a bag cut short (killed process, full disk)
    keeps every message up to its last flushed chunk; `recover_bag` (python -m
    biped_balance.recording.recover BAG) turns such a file into an indexed bag again.
    An exception inside a `with BagWriter(...)` block still closes the bag properly.

    Args:
        path: the bag directory (must not exist).
        namespace: topic namespace ('' : '/joint_states'; 'robot1': '/robot1/joint_states').
        custom_data: metadata custom_data (str -> str), e.g. the run description.
        typestore: a rosbags Typestore (default ROS 2 Jazzy).
        chunk_bytes: uncompressed chunk size, bytes (the most a crash can lose).

    Raises:
        ValueError: chunk_bytes < 1024, custom_data not str -> str.
        RuntimeError: the installed rosbags is outside `ROSBAGS_TESTED`.
    """

    def __init__(self, path: str | Path, *, namespace: str = '',
                 custom_data: Mapping[str, str] | None = None, typestore: Any = None,
                 chunk_bytes: int = DEFAULT_CHUNK_BYTES) -> None:
        if not isinstance(chunk_bytes, int) or chunk_bytes < 1024:
            msg = f'chunk_bytes must be an int >= 1024, got {chunk_bytes!r}'
            raise ValueError(msg)
        check_rosbags_version()
        if typestore is None:
            from rosbags.typesys import Stores, get_typestore

            typestore = get_typestore(Stores.ROS2_JAZZY)
        self.path = Path(path)
        self.namespace = namespace
        self.typestore = typestore
        self.chunk_bytes = chunk_bytes
        self._writer: Rosbag2Writer | None = None
        self._custom: dict[str, str] = {}
        for key, value in (custom_data or {}).items():
            self.set_custom_data(key, value)
        self._connections: dict[str, Connection] = {}
        self._types: dict[str, str] = {}
        self._closed = False
        self._meta_dirty = False
        #: custom_data `biped_balance.bag_state` written by `close()`.
        self.final_state = STATE_CLOSED

    # -- lifecycle ------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        """True between `open()` and `close()`."""
        return self._writer is not None

    @property
    def mcap_path(self) -> Path:
        """The MCAP file inside the bag directory."""
        return self.path / f'{self.path.name}.mcap'

    def open(self) -> None:
        """Create the bag (directory, MCAP header, provisional metadata.yaml).

        Raises:
            FileExistsError: the bag directory exists already.
            RuntimeError: the writer was opened before.
        """
        if self._writer is not None or self._closed:
            msg = f'bag {self.path} was opened before (a BagWriter writes one bag)'
            raise RuntimeError(msg)
        if self.path.exists():
            msg = f'bag directory {self.path} exists already (not overwriting)'
            raise FileExistsError(msg)
        writer = Rosbag2Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            writer.open()
        except WriterError as exc:
            raise FileExistsError(str(exc)) from None
        writer.storage.chunk_bytes = self.chunk_bytes  # type: ignore[union-attr]
        self._writer = writer
        self._custom[STATE_KEY] = STATE_OPEN
        self._write_provisional_metadata()

    def close(self) -> None:
        """Write the summary, the index and the final metadata.yaml (idempotent)."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        self._closed = True
        self._custom[STATE_KEY] = self.final_state
        for key, value in self._custom.items():
            writer.set_custom_data(key, value)
        # the blocks' counts, before rosbags writes them into metadata.yaml
        writer.storage.index_blocks()  # type: ignore[union-attr]
        writer.close()

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- topics and messages --------------------------------------------------------------

    def topic_name(self, topic: str) -> str:
        """The absolute name a topic has in this bag ('/'+name, or under the namespace)."""
        return bag_topic_name(topic, self.namespace)

    def add_topic(self, topic: str, msgtype: str | None = None) -> str:
        """Register a topic (done by the first `write` too); returns its name in the bag.

        Args:
            topic: relative name ('joint_states') or global ('/diagnostics').
            msgtype: 'pkg/msg/Name'; default the type of the topic table
                (biped_common.messages.TOPICS).

        Raises:
            ValueError: a topic outside the topic table without msgtype, or registered
                before with another type.
            RuntimeError: the bag is not open.
        """
        writer = self._require_open()
        rel, msgtype = _topic_info(topic, msgtype)
        name = self.topic_name(rel)
        known = self._types.get(name)
        if known is not None:
            if known != msgtype:
                msg = f'topic {name} is recorded as {known}, not {msgtype}'
                raise ValueError(msg)
            return name
        qos = [LATCHED_QOS] if rel in LATCHED_TOPICS else []
        conn = writer.add_connection(name, msgtype, typestore=self.typestore,
                                     offered_qos_profiles=qos)
        self._connections[name] = conn
        self._connections[topic] = conn
        self._types[name] = msgtype
        self._meta_dirty = True  # rewritten before the next message (or at close)
        return name

    def add_topics(self, topics: Iterable[str]) -> None:
        """Register several topics of the topic table."""
        for topic in topics:
            self.add_topic(topic)

    def write(self, topic: str, message: Any, stamp_ns: int, sequence: int = 0) -> None:
        """Append one message.

        Args:
            topic: the topic (as given to `add_topic`, or its name in the bag); an
                unregistered topic of the topic table is registered now.
            message: a rosbags message object of the topic's type (serialised here), or
                its CDR bytes already serialised (bytes / bytearray / memoryview).
            stamp_ns: the bag's log time, integer nanoseconds (the runner: the sample time).
            sequence: the MCAP message record's sequence: the number of the cycle record
                the message was made from (the suite: the record's `seq`; the lockstep
                runner: the tick), taken modulo 2**32; 0 for a message made from no
                record. The report counts a step of it over one as lost messages.

        Raises:
            RuntimeError: the bag is not open.
            ValueError: stamp_ns not a non-negative int, sequence not an int.
        """
        conn = self._connections.get(topic)
        if conn is None or self._writer is None:
            self.add_topic(topic)
            conn = self._connections[topic]
        if self._meta_dirty:
            self._write_provisional_metadata()
        if type(stamp_ns) is not int:
            if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, int):
                msg = f'stamp_ns must be an int (nanoseconds), got {stamp_ns!r}'
                raise ValueError(msg)
            stamp_ns = int(stamp_ns)
        if stamp_ns < 0:
            msg = f'stamp_ns must be >= 0, got {stamp_ns}'
            raise ValueError(msg)
        if not isinstance(message, (bytes, bytearray, memoryview)):
            message = self.typestore.serialize_cdr(message, conn.msgtype)
        self._append(stamp_ns, ((conn, message),), _sequence(sequence))

    def write_many(self, stamp_ns: int, items: Iterable[tuple[str, Any]],
                   sequence: int = 0) -> None:
        """Append several messages with the same log time (one tick of a runner).

        Args:
            stamp_ns: log time of all of them, ns.
            items: (topic, message or CDR bytes) pairs, as for `write`.
            sequence: the sequence of all of them (the record they were made from), as
                for `write`.
        """
        conns = self._connections
        writer = self._writer
        if writer is None or self._meta_dirty or type(stamp_ns) is not int or stamp_ns < 0 \
                or type(sequence) is not int or not 0 <= sequence <= _U32_MAX:
            for topic, message in items:
                self.write(topic, message, stamp_ns, sequence)
            return
        batch = []
        append = batch.append
        for topic, message in items:
            conn = conns.get(topic)
            if conn is None or not isinstance(message, (bytes, bytearray, memoryview)):
                self.write(topic, message, stamp_ns, sequence)
                continue
            append((conn, message))
        if batch:
            self._append(stamp_ns, batch, sequence)

    def record_block(self, layouts: Sequence[tuple[str, Sequence[bytes | str]]]) -> RecordBlock:
        """A `RecordBlock` of these topics' records, for `write_block` (topics registered).

        Args:
            layouts: per record, its topic (as for `add_topic`) and its message's layout
                parts (the encoder's `parts`, `biped_common.messages.cdr.LayoutParts`).

        Raises:
            RuntimeError: the bag is not open.
            ValueError: a topic `add_topic` refuses, a malformed layout.
        """
        writer = self._require_open()
        cids = []
        for topic, _ in layouts:
            self.add_topic(topic)
            cids.append(self._connections[topic].id)
        storage = writer.storage
        storage.block_counts = writer.counts  # type: ignore[union-attr]
        return RecordBlock([(cid, parts) for cid, (_, parts) in zip(cids, layouts,
                                                                   strict=True)])

    def write_block(self, stamp_ns: int, block: RecordBlock, data: bytes) -> None:
        """Append the records `block.pack` packed, all with log time `stamp_ns`.

        The bag then holds what `write_many` of the same messages (the same sequence, the
        publish time = the log time) would have written, byte for byte.

        Raises:
            RuntimeError: the bag is not open.
            ValueError: stamp_ns not a non-negative int, data not `block.size` bytes.
        """
        writer = self._require_open()
        if self._meta_dirty:
            self._write_provisional_metadata()
        if type(stamp_ns) is not int or stamp_ns < 0:
            msg = f'stamp_ns must be an int >= 0 (nanoseconds), got {stamp_ns!r}'
            raise ValueError(msg)
        if len(data) != block.size:
            msg = f'a block of {block.size} bytes, got {len(data)}'
            raise ValueError(msg)
        writer.storage.write_block(stamp_ns, block, data)  # type: ignore[union-attr]
        if stamp_ns < writer.min_timestamp:
            writer.min_timestamp = stamp_ns
        if stamp_ns > writer.max_timestamp:
            writer.max_timestamp = stamp_ns

    def _append(self, stamp_ns: int, batch: Sequence[tuple[Connection, Any]],
                sequence: int = 0) -> None:
        """Store serialised messages (rosbags' Writer.write without its O(n) topic check)."""
        writer = self._writer
        # the storage counts the rosbag2 writer's messages too, in its one pass
        writer.storage.write_many(stamp_ns, batch, sequence,  # type: ignore[union-attr]
                                  writer.counts)  # type: ignore[union-attr]
        if stamp_ns < writer.min_timestamp:  # type: ignore[union-attr]
            writer.min_timestamp = stamp_ns  # type: ignore[union-attr]
        if stamp_ns > writer.max_timestamp:  # type: ignore[union-attr]
            writer.max_timestamp = stamp_ns  # type: ignore[union-attr]

    def flush(self) -> None:
        """Write the pending chunk and flush the file (what is written survives a crash)."""
        writer = self._require_open()
        writer.storage.flush()  # type: ignore[union-attr]

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one metadata custom_data entry (both strings); kept in metadata.yaml.

        Raises:
            ValueError: key or value not a string.
        """
        if not isinstance(key, str) or not isinstance(value, str):
            msg = f'custom_data must map str to str, got {key!r}: {value!r}'
            raise ValueError(msg)
        self._custom[key] = value
        if self._writer is not None:
            self._meta_dirty = True

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic (bag names)."""
        writer = self._writer
        if writer is None:
            return {}
        writer.storage.index_blocks()  # type: ignore[union-attr]
        return {c.topic: writer.counts[c.id] for c in writer.connections}

    # -- helpers --------------------------------------------------------------------------

    def _require_open(self) -> Rosbag2Writer:
        if self._writer is None:
            msg = f'bag {self.path} is not open (call open() first)'
            raise RuntimeError(msg)
        return self._writer

    def _write_provisional_metadata(self) -> None:
        """metadata.yaml of a bag still being written: topics, no counts, state 'open'.

        `ros2 bag info` and rosbags read the bag from it while it is open or after a crash
        (counts 0 there; the MCAP holds the messages up to the last flushed chunk).
        """
        writer = self._writer
        assert writer is not None
        name = self.mcap_path.name
        info = {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': 0},
            'starting_time': {'nanoseconds_since_epoch': 0},
            'message_count': 0,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': c.topic, 'type': c.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                    'type_description_hash': c.digest}, 'message_count': 0}
                for c in writer.connections],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': 0},
                       'duration': {'nanoseconds': 0}, 'message_count': 0}],
            'custom_data': dict(self._custom) or None,
            'ros_distro': 'rosbags',
        }
        tmp = self.path / 'metadata.yaml.tmp'
        with tmp.open('w', encoding='utf8') as f:
            yaml.dump({'rosbag2_bagfile_information': info}, f, Dumper=_YAML_DUMPER,
                      default_flow_style=False)
        tmp.replace(self.path / 'metadata.yaml')
        self._meta_dirty = False

