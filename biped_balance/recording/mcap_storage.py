"""The bag's MCAP storage: rosbags' MCAP writer made crash-tolerant, the rosbags range tested.

It holds the per-message hot path of every recording (one struct pack per message record,
chunks closed and flushed at `DEFAULT_CHUNK_BYTES`); `writer.BagWriter` is its public face.
"""

from __future__ import annotations

import struct
import sys
from array import array
from collections import defaultdict
from collections.abc import Iterable
from io import BytesIO
from itertools import chain, takewhile
from pathlib import Path
from typing import Final

from rosbags.interfaces import Connection
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import (
    McapWriter,
    PendingChunk,
    write_channel,
    write_schema,
)

from biped_balance.recording.record_block import RecordBlock

#: Default uncompressed chunk size: a chunk is written and flushed when it reaches this, so
#: a crash loses at most this much (~0.1 s of a 1 kHz lockstep run's 14 topics).
DEFAULT_CHUNK_BYTES: Final[int] = 256 * 1024

#: The rosbags releases this writer is tested with: `FlushingMcapWriter` builds on rosbags'
#: MCAP storage class (its chunk, schema and channel bookkeeping), which rosbags does not
#: promise to keep; setup.py pins the same range (test/test_dependencies.py checks both).
ROSBAGS_TESTED: Final[tuple[tuple[int, ...], tuple[int, ...]]] = ((0, 11, 9), (0, 12))


def rosbags_version() -> tuple[int, ...]:
    """The installed rosbags release as a tuple of ints ('0.11.9' -> (0, 11, 9))."""
    from importlib.metadata import version

    parts = []
    for part in version('rosbags').split('.'):
        digits = ''.join(takewhile(str.isdigit, part))
        if not digits:
            break
        parts.append(int(digits))
    return tuple(parts)


def check_rosbags_version(found: tuple[int, ...] | None = None) -> None:
    """Refuse a rosbags release outside `ROSBAGS_TESTED` (a clear error, not a broken bag).

    Raises:
        RuntimeError: the installed (or `found`) release is outside the tested range.
    """
    found = rosbags_version() if found is None else found
    low, below = ROSBAGS_TESTED
    if not low <= found < below:
        def text(v: tuple[int, ...]) -> str:
            return '.'.join(map(str, v))
        msg = (f'rosbags {text(found)} is outside the range the bag writer is tested with '
               f'(>={text(low)},<{text(below)}): install that range')
        raise RuntimeError(msg)


_MESSAGE_HEAD = struct.Struct('<BQHIQQ')  # opcode, record length, channel, sequence, times
_RECORD_HEAD = struct.Struct('<BQ')  # opcode, record length
_CHUNK_HEAD = struct.Struct('<QQQII')  # start, end, uncompressed size, crc, compression len
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')


class FlushingMcapWriter(McapWriter):
    """rosbags' MCAP storage, made to keep what it wrote when the process dies.

    - Schema and Channel records go to the top level of the file at once (rosbags puts them
      into the first chunk, which exists on disk only once that chunk is full);
    - a chunk is closed at `chunk_bytes` (rosbags: 1 MiB) and the file flushed after it;
    - a message record is packed with one struct (rosbags builds a BytesIO per message).
    """

    chunk_bytes = DEFAULT_CHUNK_BYTES
    #: (block, log time, offset in the chunk) of the blocks not yet indexed.
    blocks: list[tuple[RecordBlock, int, int]]
    #: The message counts `index_blocks` adds to (the rosbag2 writer's).
    block_counts: dict[int, int] | None = None
    #: The channels of the blocks not yet indexed.
    block_cids: frozenset[int] = frozenset()

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.blocks = []

    def add_msgtype(self, connection: Connection) -> None:
        """Add a schema as rosbags does, then write it at the top level and flush."""
        before = len(self.schemas)
        pending, self.chunk.bio = self.chunk.bio, BytesIO()
        super().add_msgtype(connection)
        self.chunk.bio = pending
        if len(self.schemas) > before:
            write_schema(self.bio, self.schemas[-1])
            self.bio.flush()

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Add a channel as rosbags does, then write it at the top level and flush."""
        pending, self.chunk.bio = self.chunk.bio, BytesIO()
        super().add_connection(connection, offered_qos_profiles)
        self.chunk.bio = pending
        write_channel(self.bio, self.channels[-1], self.schemas)
        self.bio.flush()

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Write one message (see `write_many`)."""
        self.write_many(timestamp, ((connection, data),))

    def write_many(self, timestamp: int,
                   pairs: Iterable[tuple[Connection, bytes | memoryview]],
                   sequence: int = 0, counts: dict[int, int] | None = None) -> None:
        """`write` of several messages with one log time: one buffer write for all.

        `sequence` (uint32) goes into every message record's sequence field. `counts`: the
        rosbag2 writer's message counts per connection id, counted in the same pass (None:
        not counted here).
        """
        if self.blocks:
            # a channel's index entries stay in file order: the blocks' first, if this
            # writes to one of their channels
            pairs = tuple(pairs)
            cids = self.block_cids
            if any(conn.id in cids for conn, _ in pairs):
                self.index_blocks()
        chunk = self._chunk_at(timestamp)
        bio = chunk.bio
        pos = bio.tell()
        stats = self.channel_stats
        index = chunk.msgs
        pack = _MESSAGE_HEAD.pack
        parts: list[bytes | memoryview] = []
        append = parts.append
        for conn, data in pairs:
            cid = conn.id
            stats[cid] += 1
            if counts is not None:
                counts[cid] += 1
            index[cid].append((timestamp, pos))
            n = len(data)
            append(pack(0x05, 22 + n, cid, sequence, timestamp, timestamp))
            append(data)
            pos += 31 + n
        bio.write(b''.join(parts))
        if pos >= self.chunk_bytes:
            self.close_chunk()

    def _chunk_at(self, timestamp: int) -> PendingChunk:
        """The pending chunk, its (and the file's) time range widened to `timestamp`."""
        chunk = self.chunk
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
            if timestamp < self.message_start_time:
                self.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
            if timestamp > self.message_end_time:
                self.message_end_time = timestamp
        return chunk

    def write_block(self, timestamp: int, block: RecordBlock, data: bytes) -> None:
        """Write a tick's records packed by `block` (all with log time `timestamp`).

        The same bytes and chunking as `write_many` of the records one by one; their
        message index entries and counts are added by `index_blocks` (before any other
        write, at a chunk's close, and when the counts are read), not per tick.
        """
        chunk = self._chunk_at(timestamp)
        bio = chunk.bio
        blocks = self.blocks
        if not blocks or block is not blocks[-1][0]:
            self.block_cids = block.cid_set if not blocks else self.block_cids | block.cid_set
            index = chunk.msgs
            for cid in block.cids:  # the chunk's index order: as if written one by one now
                index[cid]  # the defaultdict's entry, created in that order
        blocks.append((block, timestamp, bio.tell()))
        bio.write(data)
        if bio.tell() >= self.chunk_bytes:
            self.close_chunk()

    def index_blocks(self) -> None:
        """Add the message index entries and counts of the blocks written since the last call.

        The counts go to `channel_stats` and to `block_counts` (the rosbag2 writer's message
        counts, set by `BagWriter.record_block`), as `write_many` counts its records.
        """
        blocks, self.blocks = self.blocks, []
        if not blocks:
            return
        counts = self.block_counts
        stats = self.channel_stats
        index = self.chunk.msgs
        if all(b[0] is blocks[0][0] for b in blocks):
            groups = [(blocks[0][0], blocks)]
        else:  # several blocks: in file order per channel, since every entry is appended
            groups = [(b[0], [b]) for b in blocks]
        for block, entries in groups:
            times = [t for _, t, _ in entries]
            starts = [pos for _, _, pos in entries]
            n = len(entries)
            for cid, offset in block.offsets:
                index[cid].extend(zip(times, [pos + offset for pos in starts], strict=True))
                stats[cid] += n
                if counts is not None:
                    counts[cid] += n

    def close_chunk(self) -> None:
        """Write the pending chunk and its message indexes, then flush the file."""
        # rosbags' close_chunk, with each message index packed in one struct call
        if self.blocks:
            self.index_blocks()
        chunk = self.chunk
        data = chunk.bio.getvalue()
        compressed = self.compressor(data)
        head = _CHUNK_HEAD.pack(chunk.message_start_time, chunk.message_end_time, len(data), 0,
                                len(self.compression)) + self.compression.encode()
        head += _U64.pack(len(compressed))
        bio = self.bio
        chunk_start = bio.tell()
        bio.write(_RECORD_HEAD.pack(0x06, len(head) + len(compressed)))
        bio.write(head)
        bio.write(compressed)
        chunk_end = bio.tell()
        offsets: list[tuple[int, int]] = []
        for cid, msgs in chunk.msgs.items():
            offsets.append((cid, bio.tell()))
            flat = array('Q', chain.from_iterable(msgs))  # (log time, offset) pairs
            if sys.byteorder != 'little':
                flat.byteswap()
            bio.write(_RECORD_HEAD.pack(0x07, 6 + 8 * len(flat)))
            bio.write(struct.pack('<HI', cid, 8 * len(flat)))
            bio.write(flat.tobytes())
        index = BytesIO()
        index.write(struct.pack('<QQQQI', chunk.message_start_time, chunk.message_end_time,
                                chunk_start, chunk_end - chunk_start, len(offsets) * 10))
        for cid, offset in offsets:
            index.write(struct.pack('<HQ', cid, offset))
        index.write(_U64.pack(bio.tell() - chunk_end))
        index.write(_U32.pack(len(self.compression)) + self.compression.encode())
        index.write(struct.pack('<QQ', len(compressed), len(data)))
        self.chunks.append(index)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))
        bio.flush()

    def flush(self) -> None:
        """Write the pending chunk (if any) and flush the file."""
        if self.chunk.bio.tell():
            self.close_chunk()


class Rosbag2Writer(Writer):
    """rosbags' rosbag2 writer on the flushing MCAP storage."""

    STORAGE_PLUGINS = {StoragePlugin.MCAP: FlushingMcapWriter}  # noqa: RUF012
