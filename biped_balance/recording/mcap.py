"""Read an MCAP file cut short by a crash as far as it goes, with the `mcap` package.

rosbags refuses an MCAP file without its footer (a recorder killed before it closed the
file leaves no summary, no index, no trailing magic). The `mcap` package's `StreamReader`
reads the records front to back and parses them; it raises at the cut. `McapScan` keeps
what it read before that, and the complete records of a chunk cut in the middle (a chunk
is one record: its header is parsed with `mcap.records.Chunk`, its body decompressed as far
as its bytes go and read with a second `StreamReader`). A record cut in the middle is
never yielded (the reader raises before it). `McapScan.truncated` tells which case it was.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from io import BytesIO
from pathlib import Path
from typing import BinaryIO, Final, NamedTuple

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.exceptions import McapError as _LibraryError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader

MAGIC: Final = b'\x89MCAP0\r\n'

#: What the `mcap` reader raises on bytes that end (or go wrong) in the middle of a record.
_CUT: Final = (EndOfFile, struct.error, _LibraryError, UnicodeDecodeError)


class McapError(ValueError):
    """The file is not an MCAP file (bad magic or no Header record first)."""


class McapMessage(NamedTuple):
    """One message: its channel, log time (ns) and serialised data."""

    channel_id: int
    log_time_ns: int
    data: bytes


class McapScan:
    """Front-to-back read of an MCAP file that survives a cut anywhere.

    Use `messages()` once; afterwards `schemas`, `channels`, `metadata`, `truncated`,
    `stop_reason` and `end_offset` describe what was found.

    Args:
        path: the .mcap file.

    Raises:
        McapError: the file does not start with the MCAP magic and a Header record.
        OSError: the file cannot be opened.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        #: Schema records by id (`mcap.records.Schema`: name, encoding, data).
        self.schemas: dict[int, Schema] = {}
        #: Channel records by id (`mcap.records.Channel`: topic, schema_id, metadata).
        self.channels: dict[int, Channel] = {}
        #: Metadata records by name (rosbag2 writes 'rosbag2' with its metadata.yaml text).
        self.metadata: dict[str, dict[str, str]] = {}
        #: The data section ended before its Data End / Footer record (the file was cut).
        self.truncated = False
        #: Why the read stopped early ('' when it reached Data End or the Footer).
        self.stop_reason = ''
        #: Byte offset of the end of the last complete top-level record.
        self.end_offset = 0
        #: The Header record's profile ('ros2'); '' when the file is cut in its header.
        self.profile = ''
        with self.path.open('rb') as bio:
            head = bio.read(len(MAGIC))
            if head != MAGIC:
                msg = f'{self.path} is not an MCAP file (no MCAP magic at its start)'
                raise McapError(msg)
            opcode = bio.read(1)
            if opcode and opcode[0] != Opcode.HEADER:
                msg = f'{self.path} is not an MCAP file (no Header record after the magic)'
                raise McapError(msg)

    def messages(self) -> Iterator[McapMessage]:
        """Yield every complete message of the data section in file order."""
        with self.path.open('rb') as bio:
            self.end_offset = len(MAGIC)
            reader = StreamReader(bio, emit_chunks=True)
            records = reader.records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    return
                except InvalidMagic:  # the trailing magic after the Footer is damaged
                    return
                except _CUT:
                    yield from self._cut_record(bio)
                    return
                self.end_offset = bio.tell()
                if isinstance(record, (DataEnd, Footer)):
                    return
                if isinstance(record, Chunk):
                    yield from self._chunk_records(_decompress(record.compression, record.data))
                else:
                    message = self._take(record)
                    if message is not None:
                        yield message

    def _take(self, record: McapRecord) -> McapMessage | None:
        """Keep a schema, channel or metadata record; a message record as a McapMessage."""
        if isinstance(record, Message):
            return McapMessage(record.channel_id, record.log_time, record.data)
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Header):
            self.profile = record.profile
        return None

    def _chunk_records(self, data: bytes) -> Iterator[McapMessage]:
        """The complete records of a chunk's (possibly partial) uncompressed body."""
        inner = StreamReader(BytesIO(data), skip_magic=True).records
        while True:
            try:
                record = next(inner)
            except (StopIteration, *_CUT):
                return
            message = self._take(record)
            if message is not None:
                yield message

    def _cut_record(self, bio: BinaryIO) -> Iterator[McapMessage]:
        """The record at `end_offset` is cut: stop there, salvaging a cut chunk's records."""
        start = self.end_offset
        bio.seek(start)
        opcode = bio.read(1)
        if not opcode:
            self._stop('the file ends without a Data End record')
            return
        if opcode[0] != Opcode.CHUNK:
            self._stop(f'record 0x{opcode[0]:02x} at byte {start} is cut')
            return
        body = bio.read()[8:]  # the rest of the file, less the record length
        try:
            chunk = Chunk.read(ReadDataStream(BytesIO(body)))
        except _CUT:
            self._stop(f'the chunk at byte {start} is cut in its header')
            return
        yield from self._chunk_records(_decompress_partial(chunk.compression, chunk.data))
        self._stop(f'the chunk at byte {start} is cut (read the records before the cut)')

    def _stop(self, reason: str) -> None:
        self.truncated = True
        self.stop_reason = reason

    def msgtype(self, channel_id: int) -> str:
        """Return the ROS type name of a channel ('' if its schema is unknown)."""
        channel = self.channels.get(channel_id)
        if channel is None:
            return ''
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ''


def _decompress(compression: str, data: bytes) -> bytes:
    """A complete chunk body, uncompressed (the compressions the `mcap` package reads)."""
    if compression == '':
        return data
    if compression == 'zstd':
        return zstandard.ZstdDecompressor().decompressobj().decompress(data)
    if compression == 'lz4':
        return bytes(lz4.frame.decompress(data))
    msg = f'unsupported MCAP chunk compression {compression!r}'
    raise McapError(msg)


def _decompress_partial(compression: str, data: bytes) -> bytes:
    """As much of a cut compressed chunk body as its complete blocks give."""
    if compression == '':
        return data
    try:
        if compression == 'zstd':
            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        if compression == 'lz4':
            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
    except (zstandard.ZstdError, RuntimeError):
        return b''
    msg = f'unsupported MCAP chunk compression {compression!r}'
    raise McapError(msg)


class TopicMessage(NamedTuple):
    """One message with its topic and type resolved (what `iter_mcap_messages` yields)."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def iter_mcap_messages(path: str | Path) -> Iterator[TopicMessage]:
    """Yield the messages of an MCAP file, complete or cut short, in file order (`McapScan`).

    Raises:
        McapError: not an MCAP file.
    """
    scan = McapScan(path)
    channels = scan.channels
    for m in scan.messages():
        channel = channels.get(m.channel_id)
        if channel is not None:
            yield TopicMessage(channel.topic, scan.msgtype(m.channel_id), m.log_time_ns, m.data)
