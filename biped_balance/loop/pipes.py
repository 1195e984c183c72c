"""The wake-up and the request/answer channel between a cycle process and its host.

- `Wakeup`: a Linux eventfd the writer increments after every record (never blocks: a
  counter at its maximum stays set) and a reader sleeps on with a timeout.
- `MessagePipe`: framed pickled messages over a non-blocking pipe (requests one way,
  answers and events the other). A frame is at most PIPE_BUF bytes, so a write is all or
  nothing; a full pipe drops the message and counts it, the sender never waits.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import struct
from typing import Final

#: Largest message frame (a pipe write up to this size is atomic: all or nothing).
PIPE_BUF: Final = select.PIPE_BUF
_LEN = struct.Struct('<I')


class Wakeup:
    """An eventfd: `wake()` never blocks, `wait(timeout_s)` sleeps until woken.

    Args:
        fd: an existing eventfd (inherited); None: a new one (non-blocking, close-on-exec).
    """

    def __init__(self, fd: int | None = None) -> None:
        if fd is None:
            fd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)  # given by pass_fds only
        else:
            os.set_blocking(fd, False)
        self.fd = fd

    def wake(self) -> None:
        """Increment the counter (a counter at its maximum is already set: nothing to do)."""
        with contextlib.suppress(BlockingIOError):
            os.eventfd_write(self.fd, 1)

    def wait(self, timeout_s: float) -> bool:
        """Sleep until a `wake()` or `timeout_s`; True when woken (the counter is reset)."""
        ready = select.select([self.fd], [], [], timeout_s)[0]
        if not ready:
            return False
        try:
            os.eventfd_read(self.fd)
        except BlockingIOError:  # another reader took it
            return False
        return True

    def close(self) -> None:
        """Close the descriptor."""
        with contextlib.suppress(OSError):
            os.close(self.fd)


class MessagePipe:
    """One end of a pipe carrying framed pickled messages; neither side ever blocks.

    A frame is a 4-byte length and a pickle, PIPE_BUF bytes at most, so each write is
    atomic: written whole or refused (EAGAIN, pipe full: dropped and counted in `dropped`).
    Only for processes that trust each other (pickle).

    Args:
        fd: the pipe end (set non-blocking here).
    """

    def __init__(self, fd: int) -> None:
        os.set_blocking(fd, False)
        self.fd = fd
        self.dropped = 0
        self.sent = 0
        self.eof = False
        self.broken = False
        self._buf = bytearray()

    def send(self, message: object) -> bool:
        """Write one message; False (and counted in `dropped`) when the pipe is full or gone.

        Raises:
            ValueError: the message pickles to more than a frame.
        """
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) + _LEN.size > PIPE_BUF:
            msg = (f'message of {len(data)} bytes is larger than a frame '
                   f'({PIPE_BUF - _LEN.size} bytes)')
            raise ValueError(msg)
        try:
            os.write(self.fd, _LEN.pack(len(data)) + data)
        except BlockingIOError:
            self.dropped += 1
            return False
        except BrokenPipeError:  # the reader is gone
            self.broken = True
            self.dropped += 1
            return False
        self.sent += 1
        return True

    def receive(self) -> list[object]:
        """The complete messages available now (never blocks); sets `eof` at the writer's end."""
        while True:
            try:
                chunk = os.read(self.fd, 65536)
            except BlockingIOError:
                break
            if not chunk:
                self.eof = True
                break
            self._buf += chunk
        out = []
        buf = self._buf
        while len(buf) >= _LEN.size:
            (n,) = _LEN.unpack_from(buf)
            if len(buf) < _LEN.size + n:
                break
            out.append(pickle.loads(bytes(buf[_LEN.size:_LEN.size + n])))
            del buf[:_LEN.size + n]
        return out

    def wait(self, timeout_s: float) -> bool:
        """Sleep until the pipe is readable (data or end) or `timeout_s`; True when readable."""
        return bool(select.select([self.fd], [], [], timeout_s)[0])

    def close(self) -> None:
        """Close the descriptor."""
        with contextlib.suppress(OSError):
            os.close(self.fd)
