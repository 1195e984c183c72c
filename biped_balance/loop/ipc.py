"""Shared memory between a cycle process and its readers: a record ring, a wake-up, messages.

One import place for `ring` (the record layout, the shared-memory ring) and `pipes` (the
eventfd wake-up, the message pipe). No ROS, no locks, nothing the writer (the 1 kHz cycle)
can wait on:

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
- `Wakeup`: a Linux eventfd the writer increments after every record (never blocks: a
  counter at its maximum stays set) and a reader sleeps on with a timeout.
- `MessagePipe`: framed pickled messages over a non-blocking pipe (requests one way,
  answers and events the other). A frame is at most PIPE_BUF bytes, so a write is all or
  nothing; a full pipe drops the message and counts it, the sender never waits.
"""

from __future__ import annotations

from biped_balance.loop.pipes import PIPE_BUF, MessagePipe, Wakeup
from biped_balance.loop.ring import (
    FIELD_KINDS,
    HEADER_WORDS,
    RING_MAGIC,
    Field,
    RecordLayout,
    Records,
    RingReader,
    RingWriter,
    create_ring_file,
    fit_text,
    ring_bytes,
)

__all__ = [
    'FIELD_KINDS',
    'HEADER_WORDS',
    'PIPE_BUF',
    'RING_MAGIC',
    'Field',
    'MessagePipe',
    'RecordLayout',
    'Records',
    'RingReader',
    'RingWriter',
    'Wakeup',
    'create_ring_file',
    'fit_text',
    'ring_bytes',
]
