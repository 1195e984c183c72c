"""The record ring in shared memory between a cycle process and its readers.

- `RecordLayout`: the fields of one period's record (float64 / int64 columns, arrays of
  them, small fixed-size UTF-8 text), defined once; writer and reader share its numpy
  structured dtype over the shared buffer.
- `RingWriter` / `RingReader`: a ring of fixed-size slots in an anonymous shared memory file
  (`memfd_create`: no name in /dev/shm, so nothing there can leak; the kernel frees it with
  the last descriptor or mapping). Each slot carries a sequence word used as a seqlock: the
  writer stores -n (being written), the record, then n, then the ring's head. A reader
  copies a slot between two reads of its word and keeps it only if both equal n: a torn or
  overwritten record is never returned, it is counted as lost like the records the writer
  lapped. A slow, stopped or dead reader loses samples and never slows the writer. The
  order argument holds on x86-64 (stores seen in program order, loads not reordered with
  loads), where this runs.
"""

from __future__ import annotations

import contextlib
import mmap
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from biped_balance.loop.pipes import Wakeup

#: Records of a layout: numpy structured rows (or one row, a 0-d array).
Records = npt.NDArray[np.void]

#: Kinds of a record field: float64, int64, fixed-size UTF-8 text.
FIELD_KINDS: Final = ('f8', 'i8', 'text')
#: The first word of a ring's header (b'BBRING01' little-endian).
RING_MAGIC: Final = int.from_bytes(b'BBRING01', 'little')
#: int64 words of the ring's header: magic, slots, record bytes, head, writer pid, spare.
HEADER_WORDS: Final = 8
_MAGIC, _SLOTS, _RECORD_BYTES, _HEAD, _WRITER_PID = range(5)


@dataclass(frozen=True)
class Field:
    """One field of a record.

    Args:
        name: the field's name (a numpy field name: unique in the layout).
        kind: 'f8' (float64), 'i8' (int64) or 'text' (UTF-8, `count` bytes, NUL-padded).
        count: array length for f8 / i8 (1: a scalar), byte size for text.
        unit: the unit ('' for none), e.g. 'rad', 'N', 'ns'.
        description: what it holds.
    """

    name: str
    kind: str = 'f8'
    count: int = 1
    unit: str = ''
    description: str = ''

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            msg = f'field name must be an identifier, got {self.name!r}'
            raise ValueError(msg)
        if self.kind not in FIELD_KINDS:
            msg = f'field {self.name}: kind must be one of {FIELD_KINDS}, got {self.kind!r}'
            raise ValueError(msg)
        if not (isinstance(self.count, int) and self.count >= 1):
            msg = f'field {self.name}: count must be an int >= 1, got {self.count!r}'
            raise ValueError(msg)

    @property
    def numpy(self) -> tuple:
        """The numpy dtype entry (text padded to whole 8-byte words)."""
        if self.kind == 'text':
            return (self.name, f'S{-(-self.count // 8) * 8}')
        return (self.name, f'<{self.kind}') if self.count == 1 else (
            self.name, f'<{self.kind}', (self.count,))


class RecordLayout:
    """The fields of one record and their numpy structured dtype (8-byte aligned).

    Args:
        fields: the fields, in order.

    Raises:
        ValueError: a duplicate or invalid field.
    """

    def __init__(self, fields: Sequence[Field]) -> None:
        self.fields = tuple(fields)
        names = [f.name for f in self.fields]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            msg = f'duplicate record fields: {dup}'
            raise ValueError(msg)
        if not self.fields:
            msg = 'a record needs at least one field'
            raise ValueError(msg)
        self.dtype = np.dtype([f.numpy for f in self.fields])
        self.size = self.dtype.itemsize
        self.by_name = {f.name: f for f in self.fields}

    def empty(self) -> Records:
        """A zeroed record (a numpy array of shape ())."""
        return np.zeros((), dtype=self.dtype)

    def pack(self, values: Mapping[str, object], out: Records) -> None:
        """Write `values` (field name -> value) into record `out`; text is UTF-8, cut to fit.

        Raises:
            KeyError: a name that is not a field.
        """
        for name, value in values.items():
            f = self.by_name[name]
            if f.kind == 'text':
                raw = value.encode() if isinstance(value, str) else bytes(value)  # type: ignore[call-overload]  # bytes-like
                out[name] = raw[:f.count]
            else:
                out[name] = value

    @staticmethod
    def text(value: bytes | np.bytes_) -> str:
        """A text field's value as str (invalid UTF-8 at a cut replaced)."""
        return bytes(value).rstrip(b'\0').decode('utf-8', errors='replace')

    def table(self) -> str:
        """The layout as a Markdown table (name, type, unit, description)."""
        rows = ['| field | type | unit | description |', '|---|---|---|---|']
        for f in self.fields:
            kind = (f'utf-8[{f.count}]' if f.kind == 'text'
                    else f.kind if f.count == 1 else f'{f.kind}[{f.count}]')
            rows.append(f'| `{f.name}` | {kind} | {f.unit} | {f.description} |')
        return '\n'.join(rows)


def ring_bytes(layout: RecordLayout, slots: int) -> int:
    """Bytes of a ring of `slots` records of `layout` (header included)."""
    return HEADER_WORDS * 8 + slots * (8 + layout.size)


def create_ring_file(layout: RecordLayout, slots: int, name: str = 'cycle-ring') -> int:
    """A new anonymous shared memory file sized for the ring; its descriptor.

    Raises:
        ValueError: fewer than 2 slots.
    """
    if slots < 2:
        msg = f'a ring needs at least 2 slots, got {slots}'
        raise ValueError(msg)
    # close-on-exec: only a process started with it in pass_fds gets it
    fd = os.memfd_create(name, os.MFD_CLOEXEC)
    os.ftruncate(fd, ring_bytes(layout, slots))
    return fd


class _Ring:
    """The mapping of a ring file and its numpy views (header words, slot array)."""

    def __init__(self, fd: int, layout: RecordLayout, slots: int | None = None) -> None:
        size = os.fstat(fd).st_size
        self.map = mmap.mmap(fd, size, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        self.header = np.ndarray((HEADER_WORDS,), dtype='<i8', buffer=self.map)
        if slots is None:  # a reader: the writer's header says
            if int(self.header[_MAGIC]) != RING_MAGIC:
                self.close()
                msg = 'not a record ring (bad magic): the writer has not initialised it'
                raise ValueError(msg)
            slots = int(self.header[_SLOTS])
            record_bytes = int(self.header[_RECORD_BYTES])
            if record_bytes != layout.size:
                self.close()
                msg = (f'the ring holds {record_bytes}-byte records, the '
                       f'layout is {layout.size} bytes: writer and reader disagree')
                raise ValueError(msg)
        if size < ring_bytes(layout, slots):
            self.close()
            msg = f'ring file of {size} bytes is too small for {slots} slots'
            raise ValueError(msg)
        self.layout = layout
        self.n_slots = slots
        self.slot_dtype = np.dtype([('seq', '<i8'), ('rec', layout.dtype)])
        self.slots = np.ndarray((slots,), dtype=self.slot_dtype, buffer=self.map,
                                offset=HEADER_WORDS * 8)
        self.seq = self.slots['seq']
        self.rec = self.slots['rec']

    def close(self) -> None:
        """Drop the views and unmap (a view still held elsewhere keeps the mapping)."""
        for name in ('slots', 'seq', 'rec', 'header'):
            self.__dict__.pop(name, None)
        with contextlib.suppress(BufferError):  # exported views still alive
            self.map.close()


class RingWriter:
    """The single writer of a ring: never blocks, never waits on a reader.

    Args:
        fd: the ring file (`create_ring_file`).
        layout: the record layout.
        slots: slots in the ring.
        wakeup: incremented after each record (None: no wake-up).
    """

    def __init__(self, fd: int, layout: RecordLayout, slots: int,
                 wakeup: Wakeup | None = None) -> None:
        self._ring = _Ring(fd, layout, slots)
        self.layout = layout
        self.wakeup = wakeup
        h = self._ring.header
        h[_SLOTS] = slots
        h[_RECORD_BYTES] = layout.size
        h[_WRITER_PID] = os.getpid()
        h[_HEAD] = 0
        h[_MAGIC] = RING_MAGIC
        self.n = 0  # records committed
        self._open = 0

    @property
    def n_slots(self) -> int:
        """Slots in the ring."""
        return self._ring.n_slots

    def slot(self) -> Records:
        """The next record's slot, marked as being written: fill it, then `commit()`.

        The view is the shared memory itself (shape ()): no copy.
        """
        n = self.n + 1
        i = n % self._ring.n_slots
        self._ring.seq[i] = -n  # readers discard this slot from now on
        self._open = n
        return self._ring.rec[i, ...]  # a 0-d view of the slot

    def commit(self) -> int:
        """Publish the slot filled since `slot()`; wake the reader; return its sequence."""
        n = self._open
        if n != self.n + 1:
            msg = 'commit() without slot()'
            raise RuntimeError(msg)
        self._ring.seq[n % self._ring.n_slots] = n
        self._ring.header[_HEAD] = n
        self.n = n
        if self.wakeup is not None:
            self.wakeup.wake()
        return n

    @property
    def next_index(self) -> int:
        """The slot index of the record `slot()` hands out next."""
        return (self.n + 1) % self._ring.n_slots

    def fields_view(self, names: Sequence[str]) -> Records:
        """A (slots,) view of some fields of every slot (numpy multi-field index: no copy).

        Writing `view[next_index] = (v1, v2, ...)` between `slot()` and `commit()` sets
        those fields of the record being written in one assignment.
        """
        return self._ring.rec[list(names)]

    def put(self, record: Records | Mapping[str, object]) -> int:
        """Write one record (an array of the layout's dtype, or field name -> value)."""
        out = self.slot()
        if isinstance(record, np.ndarray):
            out[()] = record
        else:
            out[()] = 0
            self.layout.pack(record, out)
        return self.commit()

    def close(self) -> None:
        """Unmap."""
        self._ring.close()


class RingReader:
    """A reader of a ring: copies out the records it has not read, counts the ones it lost.

    Args:
        fd: the ring file (the writer has initialised it).
        layout: the record layout (must match the writer's size).
        from_start: read from the first record (default: from the newest on).

    Attributes:
        lost: records never returned: lapped by the writer or torn while copied.
        torn: of those, the ones discarded after the copy (the writer was rewriting them).
        read_count: records returned.
    """

    def __init__(self, fd: int, layout: RecordLayout, *, from_start: bool = False) -> None:
        self._ring = _Ring(fd, layout)
        self.layout = layout
        self.next = 1 if from_start else int(self._ring.header[_HEAD]) + 1
        self.lost = 0
        self.torn = 0
        self.read_count = 0

    @property
    def head(self) -> int:
        """The sequence number of the newest committed record (0: none yet)."""
        return int(self._ring.header[_HEAD])

    @property
    def writer_pid(self) -> int:
        """The writer's process id, as it wrote it."""
        return int(self._ring.header[_WRITER_PID])

    def read(self, limit: int | None = None) -> Records:
        """The records committed since the last call, oldest first (a copy).

        At most n_slots - 1 are available (the slot after the head may be being written);
        older ones are counted in `lost`, as are records torn while copied.

        Args:
            limit: return at most this many (the oldest; the rest stay for the next call).
        """
        ring = self._ring
        head = int(ring.header[_HEAD])
        first = self.next
        if head < first:
            return np.empty(0, dtype=self.layout.dtype)
        keep = ring.n_slots - 1
        if head - first + 1 > keep:
            self.lost += head - first + 1 - keep
            first = head - keep + 1
        last = head if limit is None else min(head, first + limit - 1)
        want = np.arange(first, last + 1, dtype=np.int64)
        idx = want % ring.n_slots
        before = ring.seq[idx]  # fancy indexing: copies
        data = ring.rec[idx]
        after = ring.seq[idx]
        good = (before == want) & (after == want)
        self.next = last + 1
        n_good = int(np.count_nonzero(good))
        bad = want.size - n_good
        if bad:
            self.lost += bad
            self.torn += int(np.count_nonzero((before == want) & (after != want)))
            data = data[good]
        self.read_count += n_good
        return data

    def close(self) -> None:
        """Unmap."""
        self._ring.close()


def fit_text(text: str, max_bytes: int) -> str:
    """`text` cut to at most `max_bytes` of UTF-8 (never inside a character)."""
    raw = text.encode()
    if len(raw) <= max_bytes:
        return text
    return raw[:max_bytes].decode('utf-8', errors='ignore')
