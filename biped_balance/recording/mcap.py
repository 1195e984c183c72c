r"""A small, tolerant MCAP record scanner: reads a file cut short by a crash as far as it goes.

rosbags refuses an MCAP file without its footer (a recorder killed before it closed the
file leaves no summary, no index, no trailing magic). The format is simple enough to scan
front to back (https://mcap.dev/spec): the magic `\x89MCAP0\r\n`, then records of
`opcode u8 + length u64 + body`. The data section holds Schema (0x03), Channel (0x04) and
Message (0x05) records, either directly or inside Chunk (0x06) records whose body may be
compressed (lz4 frame or zstd). Integers are little endian; a string is `u32 length +
UTF-8`, a byte array `u32 length + bytes`, a map `u32 byte length + key/value strings`.

The scanner yields the messages in file order until the data ends (Data End 0x0F or the
Footer 0x02) or the bytes run out. A record cut in the middle is dropped; inside a cut
chunk, the records whose bytes are complete (after a partial decompression for lz4/zstd)
are still yielded. `McapScan.truncated` tells the caller which case it was.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Final, NamedTuple

MAGIC: Final = b'\x89MCAP0\r\n'

OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_METADATA: Final = 0x0C
OP_DATA_END: Final = 0x0F

_RECORD_HEAD = struct.Struct('<BQ')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_MESSAGE_HEAD = struct.Struct('<HIQQ')   # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct('<QQQI')     # start, end, uncompressed size, crc


class McapError(ValueError):
    """The file is not an MCAP file (bad magic or a malformed header)."""


@dataclass(frozen=True, slots=True)
class McapSchema:
    """Schema record: id, type name, encoding ('ros2msg'), definition text."""

    id: int
    name: str
    encoding: str
    data: str


@dataclass(frozen=True, slots=True)
class McapChannel:
    """Channel record: id, schema id, topic, message encoding ('cdr'), metadata."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str] = field(default_factory=dict)


class McapMessage(NamedTuple):
    """One message: its channel, log time (ns) and serialised data."""

    channel_id: int
    log_time_ns: int
    data: bytes


class _Cursor:
    """Read fields off a bytes body (raises IndexError past its end)."""

    __slots__ = ('buf', 'pos')

    def __init__(self, buf: bytes | memoryview, pos: int = 0) -> None:
        self.buf = buf
        self.pos = pos

    def take(self, size: int) -> bytes:
        end = self.pos + size
        if end > len(self.buf):
            raise IndexError(end)
        out = bytes(self.buf[self.pos:end])
        self.pos = end
        return out

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack('<Q', self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode('utf-8', errors='replace')

    def string_map(self) -> dict[str, str]:
        body = _Cursor(self.take(self.u32()))
        out = {}
        while body.pos < len(body.buf):
            key = body.string()
            out[key] = body.string()
        return out


class McapScan:
    """Front-to-back scan of an MCAP file that survives a cut anywhere.

    Use `messages()` once; afterwards `schemas`, `channels`, `metadata`, `truncated`,
    `end_offset` and `complete_records` describe what was found.

    Args:
        path: the .mcap file.

    Raises:
        McapError: the file does not start with the MCAP magic and a Header record.
        OSError: the file cannot be opened.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.schemas: dict[int, McapSchema] = {}
        self.channels: dict[int, McapChannel] = {}
        #: Metadata records by name (rosbag2 writes 'rosbag2' with its metadata.yaml text).
        self.metadata: dict[str, dict[str, str]] = {}
        #: The data section ended before its Data End / Footer record (the file was cut).
        self.truncated = False
        #: Why the scan stopped early ('' when it reached Data End or the Footer).
        self.stop_reason = ''
        #: Byte offset of the end of the last complete top-level record.
        self.end_offset = 0
        self.profile = ''
        with self.path.open('rb') as bio:
            head = bio.read(len(MAGIC))
            if head != MAGIC:
                msg = f'{self.path} is not an MCAP file (no MCAP magic at its start)'
                raise McapError(msg)
            rec = bio.read(_RECORD_HEAD.size)
            if len(rec) < _RECORD_HEAD.size:        # cut in the header: no data at all
                self._data_start = len(MAGIC) + len(rec)
                return
            if rec[0] != OP_HEADER:
                msg = f'{self.path} is not an MCAP file (no Header record after the magic)'
                raise McapError(msg)
            (_, length) = _RECORD_HEAD.unpack(rec)
            body = bio.read(length)
            if len(body) == length:
                try:
                    self.profile = _Cursor(body).string()
                except IndexError:
                    self.profile = ''
            self._data_start = len(MAGIC) + _RECORD_HEAD.size + length

    def messages(self) -> Iterator[McapMessage]:
        """Yield every complete message of the data section in file order."""
        with self.path.open('rb') as bio:
            bio.seek(self._data_start)
            self.end_offset = self._data_start
            yield from self._top_level(bio)

    def _top_level(self, bio: BinaryIO) -> Iterator[McapMessage]:
        while True:
            head = bio.read(_RECORD_HEAD.size)
            if not head:
                self._stop('the file ends without a Data End record')
                return
            if len(head) < _RECORD_HEAD.size:
                self._stop(f'a record header is cut at byte {self.end_offset}')
                return
            op, length = _RECORD_HEAD.unpack(head)
            if op in (OP_DATA_END, OP_FOOTER):
                return
            if op == OP_CHUNK:
                yield from self._chunk(bio, length)
                if self.truncated:
                    return
                continue
            body = bio.read(length)
            if len(body) < length:
                self._stop(f'record 0x{op:02x} at byte {self.end_offset} is cut')
                return
            self.end_offset += _RECORD_HEAD.size + length
            message = self._record(op, body)
            if message is not None:
                yield message

    def _stop(self, reason: str) -> None:
        self.truncated = True
        self.stop_reason = reason

    def _chunk(self, bio: BinaryIO, length: int) -> Iterator[McapMessage]:
        start = self.end_offset
        body = bio.read(length)
        complete = len(body) == length
        try:
            cur = _Cursor(body)
            cur.take(_CHUNK_HEAD.size)  # start/end time, uncompressed size, crc: unused
            compression = cur.string()
            records_size = cur.u64()
        except IndexError:
            self._stop(f'the chunk at byte {start} is cut in its header')
            return
        data = body[cur.pos:cur.pos + records_size]
        if complete and len(data) == records_size:
            records = _decompress(compression, data)
        else:
            records = _decompress_partial(compression, data)
        yield from self._inner(records)
        if complete:
            self.end_offset = start + _RECORD_HEAD.size + length
        else:
            self._stop(f'the chunk at byte {start} is cut (read the records before the cut)')

    def _inner(self, records: bytes) -> Iterator[McapMessage]:
        pos = 0
        end = len(records)
        head_size = _RECORD_HEAD.size
        while pos + head_size <= end:
            op, length = _RECORD_HEAD.unpack_from(records, pos)
            body_start = pos + head_size
            if body_start + length > end:
                return
            body = records[body_start:body_start + length]
            pos = body_start + length
            message = self._record(op, body)
            if message is not None:
                yield message

    def _record(self, op: int, body: bytes) -> McapMessage | None:
        if op == OP_MESSAGE:
            if len(body) < _MESSAGE_HEAD.size:
                return None
            channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body)
            return McapMessage(channel_id, log_time, body[_MESSAGE_HEAD.size:])
        try:
            cur = _Cursor(body)
            if op == OP_SCHEMA:
                sid = cur.u16()
                name = cur.string()
                encoding = cur.string()
                text = cur.take(cur.u32()).decode('utf-8', errors='replace')
                self.schemas[sid] = McapSchema(sid, name, encoding, text)
            elif op == OP_CHANNEL:
                cid = cur.u16()
                sid = cur.u16()
                topic = cur.string()
                encoding = cur.string()
                self.channels[cid] = McapChannel(cid, sid, topic, encoding, cur.string_map())
            elif op == OP_METADATA:
                name = cur.string()
                self.metadata[name] = cur.string_map()
        except IndexError:
            return None
        return None

    def msgtype(self, channel_id: int) -> str:
        """Return the ROS type name of a channel ('' if its schema is unknown)."""
        channel = self.channels.get(channel_id)
        if channel is None:
            return ''
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ''


def _decompress(compression: str, data: bytes) -> bytes:
    if compression == '':
        return data
    if compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(data)
    if compression == 'zstd':
        return _zstd().decompress(data)
    msg = f'unsupported MCAP chunk compression {compression!r}'
    raise McapError(msg)


def _decompress_partial(compression: str, data: bytes) -> bytes:
    """Decompress as much of a cut compressed stream as its complete blocks allow."""
    if compression == '':
        return data
    try:
        if compression == 'lz4':
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data)
        if compression == 'zstd':
            return _zstd().ZstdDecompressor().decompress(data)
    except Exception:
        return b''
    msg = f'unsupported MCAP chunk compression {compression!r}'
    raise McapError(msg)


def _zstd():
    try:
        from compression import zstd  # Python >= 3.14
    except ImportError:
        from backports import zstd
    return zstd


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
