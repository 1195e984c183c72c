"""Read an MCAP file record by record up to a cut (a crash), and rebuild an indexed bag from it.

Usage: python -m biped_balance.recording.recover BAG [OUT]   (OUT default: BAG-recovered)
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from ruamel.yaml import YAML

MCAP_MAGIC: Final[bytes] = b'\x89MCAP0\r\n'

_OP_SCHEMA: Final = 0x03
_OP_CHANNEL: Final = 0x04
_OP_MESSAGE: Final = 0x05
_OP_CHUNK: Final = 0x06
_OP_FOOTER: Final = 0x02
_OP_DATA_END: Final = 0x0F

_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_MSG = struct.Struct('<HIQQ')


@dataclass(frozen=True)
class McapMessage:
    """One message record of an MCAP file.

    Attributes:
        topic: the channel's topic.
        msgtype: the schema name ('sensor_msgs/msg/JointState').
        log_time_ns: the record's log time, ns.
        data: the serialised message (CDR for rosbag2).
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def _string(buf: bytes, at: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, at)
    end = at + 4 + n
    if end > len(buf):
        raise IndexError
    return buf[at + 4:end].decode(), end


def _records(buf: bytes, start: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, content) of each complete record in buf[start:end]; stops at a cut."""
    at = start
    while at + 9 <= end:
        op = buf[at]
        (length,) = _U64.unpack_from(buf, at + 1)
        content_end = at + 9 + length
        if content_end > end:
            return
        yield op, buf[at + 9:content_end]
        at = content_end


def iter_mcap_messages(path: str | Path) -> Iterator[McapMessage]:
    """Yield the messages of an MCAP file, complete or cut short, in file order.

    Reads records from the start (no summary, no index needed): top-level and in
    (uncompressed) chunks. A chunk or record cut by the end of the file is skipped, so a
    file truncated at any byte yields exactly the messages of its complete records.

    Raises:
        ValueError: not an MCAP file (bad magic), or a compressed chunk.
    """
    buf = Path(path).read_bytes()
    if buf[:8] != MCAP_MAGIC:
        msg = f'{path}: not an MCAP file (magic {buf[:8]!r})'
        raise ValueError(msg)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}

    def handle(op: int, rec: bytes) -> Iterator[McapMessage]:
        if op == _OP_SCHEMA:
            (sid,) = _U16.unpack_from(rec, 0)
            name, _ = _string(rec, 2)
            schemas[sid] = name
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from('<HH', rec, 0)
            topic, _ = _string(rec, 4)
            channels[cid] = (topic, schemas.get(sid, ''))
        elif op == _OP_MESSAGE:
            cid, _seq, log_time, _pub = _MSG.unpack_from(rec, 0)
            topic, msgtype = channels[cid]
            yield McapMessage(topic, msgtype, log_time, rec[_MSG.size:])

    for op, rec in _records(buf, 8, len(buf)):
        if op in (_OP_FOOTER, _OP_DATA_END):
            return
        if op == _OP_CHUNK:
            compression, at = _string(rec, 28)
            if compression:
                msg = f'{path}: compressed chunk ({compression}) not supported'
                raise ValueError(msg)
            (size,) = _U64.unpack_from(rec, at)
            inner = rec[at + 8:at + 8 + size]
            for iop, irec in _records(inner, 0, len(inner)):
                yield from handle(iop, irec)
        else:
            yield from handle(op, rec)


def _custom_data(bag: Path) -> dict[str, str]:
    meta = bag / 'metadata.yaml'
    if not meta.exists():
        return {}
    data = YAML(typ='safe').load(meta.read_text(encoding='utf8')) or {}
    custom = data.get('rosbag2_bagfile_information', {}).get('custom_data') or {}
    return {str(k): str(v) for k, v in custom.items()}


def recover_bag(bag: str | Path, out: str | Path | None = None) -> tuple[Path, int]:
    """Rebuild an indexed, closed bag from a bag whose writer died (or any MCAP bag).

    Args:
        bag: the bag directory (with one .mcap and, usually, metadata.yaml).
        out: the new bag directory (must not exist); default `<bag>-recovered`.

    Returns:
        (the new bag directory, messages recovered).

    Raises:
        FileNotFoundError: no .mcap in `bag`.
        FileExistsError: `out` exists.
    """
    from biped_balance.recording.writer import STATE_KEY, BagWriter

    bag = Path(bag)
    files = sorted(bag.glob('*.mcap'))
    if not files:
        msg = f'no .mcap file in {bag}'
        raise FileNotFoundError(msg)
    out = Path(out) if out is not None else bag.with_name(bag.name + '-recovered')
    custom = _custom_data(bag)
    custom.pop(STATE_KEY, None)
    custom['biped_balance.recovered_from'] = str(bag)
    n = 0
    writer = BagWriter(out, custom_data=custom)
    writer.final_state = 'recovered'
    with writer:
        for path in files:
            for m in iter_mcap_messages(path):
                writer.add_topic(m.topic, m.msgtype)
                writer.write(m.topic, m.data, m.log_time_ns)
                n += 1
    return out, n


def main(argv: list[str] | None = None) -> int:
    """Command line: recover BAG [OUT]."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (1, 2):
        print('usage: python -m biped_balance.recording.recover BAG [OUT]', file=sys.stderr)
        return 2
    try:
        out, n = recover_bag(args[0], args[1] if len(args) == 2 else None)
    except (OSError, ValueError) as exc:
        print(f'recover: error: {exc}', file=sys.stderr)
        return 2
    print(f'recovered {n} messages into {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
