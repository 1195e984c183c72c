"""Shared memory between a cycle process and its readers: a record ring, a wake-up, messages.

One import place for `ring` (the record layout, the shared-memory ring) and `pipes` (the
eventfd wake-up, the message pipe). No ROS, no locks, nothing the writer (the 1 kHz cycle)
can wait on:

- `RecordLayout`, `RingWriter` / `RingReader` (module `ring`): one period's record, defined
  once, and the seqlock ring of fixed-size slots in an anonymous shared memory file that a
  slow, stopped or dead reader can never slow (read `ring`'s docstring for the protocol).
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
