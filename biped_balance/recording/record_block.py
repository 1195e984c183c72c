"""A tick's MCAP message records (several channels, one log time) packed by one struct call.

A 1 kHz recording writes the same dozen fixed-layout messages every tick (the lockstep
runner's bag: joint states, wrenches, load cells, CoPs, command, the mock's truth). Packed
one message at a time, the records cost more than the control cycle's own bridge stage:
a dozen encoder calls, stamp splits, record headers and index entries per tick. Their
layouts are fixed for a run, so the whole tick is one struct: the record headers' opcode,
length and channel id and the messages' constant parts (CDR header, frame ids, names,
counts, padding) are baked in as constant runs, and one call packs the tick's variable
fields: per record its sequence and log / publish time, then the message's own fields in
the order its encoder takes them (`biped_common.messages.cdr.LayoutParts`). The bytes are
exactly those of the records written one by one (tested); `FlushingMcapWriter.write_block`
writes them and defers the message index entries.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Final

#: A message record's head: opcode 0x05, record length, channel id (then sequence, log time
#: and publish time, the variable part of the head).
_RECORD_CONST = struct.Struct('<BQH')
#: The head's variable part: sequence (uint32), log time, publish time (uint64 ns).
HEAD_FIELDS: Final[str] = 'IQQ'
#: The struct codes a message's variable field may have (numbers; no strings, no padding).
_NUMBER_CODES: Final[frozenset[str]] = frozenset('bBhHiIlLqQefd?')
#: Bytes of a message record before its data.
RECORD_HEAD_BYTES: Final[int] = 31


def _part_bytes(part: bytes | str) -> int:
    return len(part) if isinstance(part, bytes) else struct.calcsize('<' + part)


def _is_number_code(part: str) -> bool:
    """A struct code of one or more numbers: an optional count and one of `_NUMBER_CODES`."""
    count, code = part[:-1], part[-1:]
    return code in _NUMBER_CODES and (not count or (count.isdigit() and int(count) > 0))


def _part_count(part: str) -> int:
    """How many values a variable field takes ('6d' -> 6, 'I' -> 1)."""
    return int(part[:-1]) if part[:-1] else 1


class RecordBlock:
    """The message records of several channels with one log time, as one struct.

    Args:
        channels: per record in the block, its channel id and its message's layout parts
            (constant bytes and variable struct codes, `LayoutParts`).

    Attributes:
        size: bytes of the block.
        offsets: per record, (channel id, offset of its record in the block).
        cids: the records' channel ids, in order; cid_set: the same as a set.
        n_values: how many message fields `pack` takes after the sequence and the time.
        pack: ``pack(sequence, time_ns, *fields) -> bytes``: every record with that
            sequence and log = publish time; `fields` are the messages' variable fields,
            record after record.

    Raises:
        ValueError: no channels, a layout part that is neither bytes nor a struct code,
            a channel id outside uint16.
    """

    def __init__(self, channels: Sequence[tuple[int, Sequence[bytes | str]]]) -> None:
        if not channels:
            msg = 'a record block needs at least one channel'
            raise ValueError(msg)
        fmt: list[str] = ['<']
        consts: list[bytes] = []
        pending = bytearray()
        args: list[str] = []  # the struct's arguments: 'cN' constants, 'vN' values
        offsets: list[tuple[int, int]] = []
        size = 0
        values: list[str] = []

        def constants() -> None:  # the constant bytes so far, as one run
            nonlocal pending
            if pending:
                fmt.append(f'{len(pending)}s')
                args.append(f'c{len(consts)}')
                consts.append(bytes(pending))
                pending = bytearray()

        def variable(code: str) -> None:
            constants()
            fmt.append(code)
            for _ in range(_part_count(code)):
                values.append(f'v{len(values)}')
                args.append(values[-1])

        for cid, parts in channels:
            if not (isinstance(cid, int) and 0 <= cid <= 0xFFFF):
                msg = f'channel id must be a uint16, got {cid!r}'
                raise ValueError(msg)
            for part in parts:
                if not isinstance(part, (bytes, str)):
                    msg = f'layout parts are bytes or struct codes, got {part!r}'
                    raise ValueError(msg)
                if isinstance(part, str) and not _is_number_code(part):
                    msg = f'not a struct code of numbers (such as "6d"): {part!r}'
                    raise ValueError(msg)
            data_bytes = sum(_part_bytes(p) for p in parts)
            offsets.append((cid, size))
            pending += _RECORD_CONST.pack(0x05, 22 + data_bytes, cid)
            constants()
            fmt.append(HEAD_FIELDS)
            args.extend(('seq', 't', 't'))  # every record: the block's sequence and time
            for part in parts:
                if isinstance(part, bytes):
                    pending += part
                else:
                    variable(part)
            size += RECORD_HEAD_BYTES + data_bytes
        constants()
        self._struct = struct.Struct(''.join(fmt))
        if self._struct.size != size:  # a code with native alignment would break this
            msg = f'block layout is {self._struct.size} bytes, expected {size}'
            raise ValueError(msg)
        self.size = size
        self.offsets: tuple[tuple[int, int], ...] = tuple(offsets)
        self.cids: tuple[int, ...] = tuple(c for c, _ in offsets)
        self.cid_set: frozenset[int] = frozenset(self.cids)
        self.n_values = len(values)
        self.pack: Callable[..., bytes] = _packer(self._struct.pack, consts, args, values)


def _packer(pack: Callable[..., bytes], consts: Sequence[bytes], args: Sequence[str],
            values: Sequence[str]) -> Callable[..., bytes]:
    """``f(seq, t, *values) -> pack(...)`` with the constant runs put in their places.

    Generated once per block (as `collections.namedtuple` and `dataclasses` generate
    their methods): a loop interleaving constants and values costs about as much as the
    pack itself, a call with the constants as names in place does not.
    """
    namespace: dict[str, object] = {'_pack': pack}
    namespace.update({f'c{i}': c for i, c in enumerate(consts)})
    source = (f'def pack({", ".join(("seq", "t", *values))}):\n'
              f'    return _pack({", ".join(args)})\n')
    exec(source, namespace)
    return namespace['pack']  # type: ignore[return-value]
