"""Read whole topics of an indexed MCAP file as arrays: the report's path for long bags.

A rosbag2 MCAP file closed cleanly ends with a summary (read with the `mcap` package):
a chunk index per chunk, and after each chunk a message index per channel listing every
message's (log time, offset in the chunk). With uncompressed chunks (how this package
records), the messages of one topic are then found without reading the others: their
offsets come straight from the message indexes, and when all of a topic's messages have
one length (every fixed-layout stamped message of the topic table, and a JointState with
fixed joint names) the whole topic is gathered from a memory map into one (n, length)
byte array, batch by batch, with no per-message Python object. A one-hour, 1 kHz bag (43
million messages) is read this way in seconds, where reading message by message takes
tens of minutes.

What this path does not take (compressed chunks, no summary, a file cut short, messages of
different lengths) returns None or a list of bytes, and the caller reads those messages
one by one.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: MCAP opcodes (mcap specification).
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
#: A message record: opcode (1), record length (8), channel (2), sequence (4, bytes 11:15),
#: log time (8), publish time (8), then the data.
_MESSAGE_HEAD_BYTES = 31
_MESSAGE_FIELDS_BYTES = 22
#: Rows gathered at once (bounds the index array: rows x message length x 8 bytes).
BATCH_ROWS = 100_000


class McapIndexError(ValueError):
    """An MCAP file's index does not describe its records (the caller reads it otherwise)."""


@dataclass(frozen=True)
class TopicBatch:
    """Some messages of one topic, in log-time order.

    Attributes:
        topic: the bag topic name.
        msgtype: its ROS type name.
        log_ns: log times, ns (n,).
        fixed: (n, length) uint8 rows when the messages share one length, else None.
        raws: the messages as bytes when they do not (else empty).
        sequence: the message records' sequence fields (n,) uint32 (the recorders of this
            package: the number of the cycle record a message was made from; 0 when the
            recorder numbers none), None when not read.
    """

    topic: str
    msgtype: str
    log_ns: np.ndarray
    fixed: np.ndarray | None
    raws: tuple[bytes, ...] = ()
    sequence: np.ndarray | None = None


class IndexedMcap:
    """The message index of one uncompressed, cleanly closed MCAP file.

    Args:
        path: the .mcap file.

    Raises:
        McapIndexError: no summary, no chunk index, compressed chunks, or an index that
            points outside the file or at records that are not messages of its channel.
    """

    def __init__(self, path: str | Path) -> None:
        from mcap.reader import make_reader

        self.path = Path(path)
        with self.path.open('rb') as f:
            try:
                summary = make_reader(f).get_summary()
            except Exception as exc:  # the mcap package's errors: no footer, bad magic ...
                msg = f'{self.path}: no readable MCAP summary ({exc})'
                raise McapIndexError(msg) from None
        if summary is None or not summary.chunk_indexes:
            msg = f'{self.path}: the MCAP file has no chunk index'
            raise McapIndexError(msg)
        compressed = {c.compression for c in summary.chunk_indexes} - {''}
        if compressed:
            msg = f'{self.path}: compressed chunks ({", ".join(sorted(compressed))})'
            raise McapIndexError(msg)
        # a plain array over the memory map (np.memmap's indexing is slower)
        self.map = np.memmap(self.path, dtype=np.uint8, mode='r').view(np.ndarray)
        schemas = summary.schemas
        self.topics: dict[int, tuple[str, str]] = {
            cid: (ch.topic, schemas[ch.schema_id].name if ch.schema_id in schemas else '')
            for cid, ch in summary.channels.items()}
        self.chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)

    def _u(self, offset: int, fmt: str) -> int:
        """The little-endian integer (`struct` format `fmt`) at `offset` of the file."""
        size = struct.calcsize(fmt)
        if offset < 0 or offset + size > self.map.size:
            msg = f'{self.path}: index offset {offset} outside the file'
            raise McapIndexError(msg)
        return int(struct.unpack_from(fmt, self.map, offset)[0])

    def segments(self, channel_id: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """(log_ns, absolute record offsets) of one channel's messages, chunk by chunk."""
        segs = []
        m = self.map
        for chunk in self.chunks:
            index_at = chunk.message_index_offsets.get(channel_id)
            if index_at is None:
                continue
            # chunk record: opcode, length, start, end, uncompressed size (8 each but the
            # opcode), crc (4), compression (4 + n), records length (8), then the records
            records_at = (chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4
                          + len(chunk.compression) + 8)
            if self._u(index_at, '<B') != _OP_MESSAGE_INDEX or \
                    self._u(index_at + 9, '<H') != channel_id:
                msg = f'{self.path}: no message index of channel {channel_id} at {index_at}'
                raise McapIndexError(msg)
            n_bytes = self._u(index_at + 11, '<I')
            start = index_at + 15
            if n_bytes % 16 or start + n_bytes > m.size:
                msg = f'{self.path}: a message index of {n_bytes} bytes at {index_at}'
                raise McapIndexError(msg)
            pairs = np.frombuffer(m[start:start + n_bytes], dtype='<u8').reshape(-1, 2)
            if not pairs.size:
                continue
            at = pairs[:, 1].astype(np.int64) + records_at
            if at.min() < 0 or at.max() + _MESSAGE_HEAD_BYTES > m.size:
                msg = f'{self.path}: a message offset of channel {channel_id} outside the file'
                raise McapIndexError(msg)
            segs.append((pairs[:, 0].astype(np.int64), at))
        return segs

    def record_offsets(self, channel_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(log_ns, absolute record offsets) of every message of one channel, in file order."""
        segs = self.segments(channel_id)
        if not segs:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate([s[0] for s in segs]), np.concatenate([s[1] for s in segs])

    def _gather(self, at: np.ndarray, width: int) -> np.ndarray:
        """(n, width) bytes starting at each offset (all inside the file: checked by callers).

        One fancy index along the first axis of the file's sliding-window view: numpy copies
        each row in C, with no (n, width) index array (6x faster than byte-by-byte indexing
        for 200-byte rows, measured on a one-hour bag).
        """
        return np.lib.stride_tricks.sliding_window_view(self.map, width)[at]

    def batches(self, topics: set[str]) -> Iterator[TopicBatch]:
        """Every message of the given topics, topic by topic, in batches of BATCH_ROWS."""
        m = self.map
        for cid, (topic, msgtype) in self.topics.items():
            if topic not in topics:
                continue
            segs = self.segments(cid)
            if not segs:
                continue
            # the whole topic's heads at once (one gather, not one per chunk)
            at_all = np.concatenate([at for _, at in segs])
            head = self._gather(at_all, _MESSAGE_HEAD_BYTES)
            if np.any(head[:, 0] != _OP_MESSAGE) or \
                    np.any(np.ascontiguousarray(head[:, 9:11]).view('<u2')[:, 0] != cid):
                msg = f'{self.path}: the index of {topic} points at records of another kind'
                raise McapIndexError(msg)
            n_record = np.ascontiguousarray(head[:, 1:9]).view('<u8')[:, 0].astype(np.int64)
            length = n_record - _MESSAGE_FIELDS_BYTES
            sequence = np.ascontiguousarray(head[:, 11:15]).view('<u4')[:, 0].astype(np.uint32)
            del head
            data_at = at_all + _MESSAGE_HEAD_BYTES
            log_ns = np.concatenate([s[0] for s in segs])
            if length.min() < 0 or (data_at + length).max() > m.size:
                msg = f'{self.path}: a message of {topic} runs past the end of the file'
                raise McapIndexError(msg)
            in_order = bool(np.all(np.diff(log_ns) >= 0))
            if length.min() != length.max():
                order = np.argsort(log_ns, kind='stable')
                raws = tuple(bytes(m[a:a + n]) for a, n in zip(data_at[order].tolist(),
                                                               length[order].tolist(),
                                                               strict=True))
                yield TopicBatch(topic, msgtype, log_ns[order], None, raws, sequence[order])
                continue
            width = int(length[0])
            if not in_order:                      # rare: one gather in log-time order
                order = np.argsort(log_ns, kind='stable')
                for lo in range(0, order.size, BATCH_ROWS):
                    pick = order[lo:lo + BATCH_ROWS]
                    yield TopicBatch(topic, msgtype, log_ns[pick],
                                     self._gather(data_at[pick], width),
                                     sequence=sequence[pick])
                continue
            for lo in range(0, data_at.size, BATCH_ROWS):
                hi = lo + BATCH_ROWS
                yield TopicBatch(topic, msgtype, log_ns[lo:hi],
                                 self._gather(data_at[lo:hi], width), sequence=sequence[lo:hi])
