"""Between the cycle thread and the ROS threads, never blocking the cycle.

The hand-off queue and its drainer, the publishing rate gate, and `CoreGate` (calls run in
the core's thread).

No rclpy: the cycle side only appends to a deque and signals an eventfd.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import select
import threading
import time
import weakref
from collections.abc import Callable
from typing import Any


class HandOff:
    """Bounded FIFO from the cycle thread to a publisher: `put` never blocks.

    A full queue drops the new item and counts it. deque append/popleft are atomic, so
    no lock is taken on either side. Each `put` also signals a non-blocking Linux eventfd
    the consumer sleeps on (`wait`): the publisher runs right after the cycle that handed
    it work, in the cycle's idle time, instead of waking on a poll of its own at any
    point of the period (measured here: cycle-start error p50 103 -> 12 µs in composed
    mode). Without eventfd (not Linux) `wait` polls every millisecond.

    Args:
        capacity: items held at most.
    """

    def __init__(self, capacity: int = 256) -> None:
        if capacity < 1:
            msg = f'hand-off capacity must be >= 1, got {capacity}'
            raise ValueError(msg)
        self.capacity = capacity
        self._q: collections.deque[Any] = collections.deque()
        self.dropped = 0
        self.put_count = 0
        self._fd: int | None = None
        if hasattr(os, 'eventfd'):
            self._fd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
            # closed with the queue, when no producer can write to it any more
            weakref.finalize(self, os.close, self._fd)

    def put(self, item: Any) -> bool:
        """Queue `item` and wake the consumer; False (and counted in `dropped`) when full."""
        if len(self._q) >= self.capacity:
            self.dropped += 1
            return False
        self._q.append(item)
        self.put_count += 1
        self.wake()
        return True

    def wake(self) -> None:
        """Wake a consumer blocked in `wait` (never blocks: a full counter is already set)."""
        if self._fd is not None:
            with contextlib.suppress(BlockingIOError):  # the counter at its maximum
                os.eventfd_write(self._fd, 1)

    def wait(self, timeout_s: float) -> bool:
        """Sleep (the GIL released) until a `put` / `wake` or `timeout_s`; True when woken."""
        fd = self._fd
        if fd is None:
            time.sleep(min(timeout_s, 0.001))
            return bool(self._q)
        try:
            ready = select.select([fd], [], [], timeout_s)[0]
            if ready:
                os.eventfd_read(fd)
        except BlockingIOError:  # another consumer took the count
            return bool(self._q)
        return bool(ready)

    def drain(self, limit: int | None = None) -> list[Any]:
        """Take the queued items (at most `limit`), oldest first."""
        out = []
        q = self._q
        n = len(q) if limit is None else min(limit, len(q))
        for _ in range(n):
            out.append(q.popleft())
        return out

    def __len__(self) -> int:
        return len(self._q)


class Drainer:
    """A thread that hands the items of a `HandOff` to `consume`, woken by each `put`.

    The cycle side only appends and signals an eventfd (`HandOff.put`): no lock.

    Args:
        handoff: the queue.
        consume: called with each item; an exception is counted, never raised.
        poll_s: longest sleep between checks of the queue and the stop flag, s.
        name: thread name.
    """

    def __init__(self, handoff: HandOff, consume: Callable[[Any], object],
                 poll_s: float = 0.05, name: str = 'publisher') -> None:
        self.handoff = handoff
        self.consume = consume
        self.poll_s = poll_s
        self.errors = 0
        self.last_error = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            items = self.handoff.drain()
            if not items:
                self.handoff.wait(self.poll_s)
                continue
            self._consume(items)
        self._consume(self.handoff.drain())  # the last items (e.g. the final state)

    def _consume(self, items: list[Any]) -> None:
        for item in items:
            try:
                self.consume(item)
            except Exception as exc:  # a publish on a shut-down context, a bad message
                self.errors += 1
                self.last_error = f'{type(exc).__name__}: {exc}'

    def start(self) -> Drainer:
        """Start the thread."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Consume what is queued, then stop."""
        self._stop.set()
        self.handoff.wake()
        self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        """The thread is alive (False before `start` and once `stop` has ended it)."""
        return self._thread.is_alive()


class CoreGate:
    """Runs calls on a core in the thread that owns it (the cycle thread), from any thread.

    A service or parameter callback calls `call(fn)`: while a cycle thread is attached the
    call is queued, run by that thread at the start of its next cycle (`run_pending`), and
    its result returned (or its exception re-raised); without one it runs at once.

    Args:
        timeout_s: how long `call` waits for the cycle thread.
    """

    def __init__(self, timeout_s: float = 2.0) -> None:
        self.timeout_s = timeout_s
        self.attached = False
        self._q: collections.deque[tuple[Callable[[], Any], threading.Event, list]] = (
            collections.deque())

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run `fn()` in the core's thread and return its result.

        Raises:
            TimeoutError: the cycle thread did not run it within `timeout_s`.
        """
        if not self.attached:
            return fn()
        done = threading.Event()
        box: list = []
        self._q.append((fn, done, box))
        if not done.wait(self.timeout_s):
            msg = f'the cycle thread did not answer within {self.timeout_s} s'
            raise TimeoutError(msg)
        ok, value = box[0]
        if not ok:
            raise value
        return value

    def run_pending(self) -> None:
        """Run the queued calls (the cycle thread, at a cycle start)."""
        q = self._q
        while q:
            fn, done, box = q.popleft()
            try:
                box.append((True, fn()))
            except Exception as exc:  # handed back to the caller
                box.append((False, exc))
            done.set()


class RateGate:
    """Decimates the 1 kHz cycles to `rate_hz` (never a burst after a stall).

    Args:
        rate_hz: the publishing rate, Hz (may be changed at any time).
        period_s: the cycle period, s.
    """

    def __init__(self, rate_hz: float, period_s: float) -> None:
        self.rate_hz = rate_hz
        self.period_s = period_s
        self._next_s = -math.inf

    def due(self, now_s: float) -> bool:
        """True when the cycle at `now_s` is to be published."""
        if now_s < self._next_s:
            return False
        self._next_s = max(self._next_s + 1.0 / self.rate_hz, now_s - self.period_s)
        return True
