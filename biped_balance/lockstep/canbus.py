"""python-can's `virtual` bus with a cheaper frame copy and receive, for the lockstep loop."""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

#: CPython's `threading.Condition` keeps its waiters in `_waiters` (a deque, changed under
#: the condition's lock): `send` notifies only when a receiver waits. Without it (another
#: Python), `send` notifies every time, as `queue.Queue.put` does.
_WAITERS_KNOWN = hasattr(threading.Condition(), '_waiters')


def copy_message(msg: can.Message) -> can.Message:
    """A copy of a frame (its own data bytearray), ~15x cheaper than python-can's deepcopy."""
    c = object.__new__(can.Message)
    c.timestamp = msg.timestamp
    c.arbitration_id = msg.arbitration_id
    c.is_extended_id = msg.is_extended_id
    c.is_remote_frame = msg.is_remote_frame
    c.is_error_frame = msg.is_error_frame
    c.channel = msg.channel
    c.dlc = msg.dlc
    c.data = bytearray(msg.data)
    c.is_fd = msg.is_fd
    c.is_rx = msg.is_rx
    c.bitrate_switch = msg.bitrate_switch
    c.error_state_indicator = msg.error_state_indicator
    return c


class LockstepVirtualBus(VirtualBus):
    """python-can's VirtualBus, same channels and delivery, made cheaper per frame.

    Frames go through python-can's channel registry and receive queues exactly as with
    `can.Bus(interface='virtual')` (a stock virtual bus on the same channel sees them and
    is seen). It keeps to python-can's subclassing contract: `send` (abstract in `BusABC`)
    and `_recv_internal` are overridden, `recv`, the software filters (`set_filters`, as
    `BusABC.recv` applies them) and the rest are python-can's. What differs: a frame is
    copied field by field instead of `deepcopy` (4.4 -> 0.3 us here) and put into an
    unbounded receive queue as `queue.Queue.put` puts it, written out without its three
    calls (a receiver blocked on another thread is still woken); a receive with
    timeout 0 pops a waiting frame from the (unbounded) receive queue's deque, without the
    queue's lock, its blocking `get` and the `Empty` exception when nothing waits; and
    with no filters set, `_recv_internal` tells `BusABC.recv` that the frame needs no
    filtering. Meant for one thread (the lockstep loop); with a timeout, the receive is
    python-can's blocking one.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of `msg` to every other bus of the channel (never blocks).

        To an unbounded receive queue (the default, ``rx_queue_size`` 0) the copy is put as
        `queue.Queue.put` puts it, written out: under the queue's mutex, appended to its
        deque, ``unfinished_tasks`` counted, and a receiver blocked in ``recv(timeout)``
        on another thread woken (`notify`, only called when one waits). A bounded queue
        takes its own ``put_nowait``.

        Raises:
            can.CanOperationError: the bus is shut down, or a receiver's queue (of a
                bounded `rx_queue_size`) is full.
        """
        if not self._open:  # VirtualBus._check_if_open, inline
            msg_ = 'Cannot operate on a closed bus'
            raise can.CanOperationError(msg_)
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        receive_own = self.receive_own_messages
        channel_id = self.channel_id
        all_sent = True
        for bus_queue in self.channel:
            is_rx = bus_queue is not own
            if not (is_rx or receive_own):
                continue
            c = copy_message(msg)
            c.timestamp = timestamp
            c.channel = channel_id
            c.is_rx = is_rx
            if bus_queue.maxsize > 0:
                try:
                    bus_queue.put_nowait(c)
                except queue.Full:
                    all_sent = False
                continue
            with bus_queue.mutex:
                bus_queue.queue.append(c)
                bus_queue.unfinished_tasks += 1
                not_empty = bus_queue.not_empty
                if not _WAITERS_KNOWN or not_empty._waiters:  # type: ignore[attr-defined]
                    not_empty.notify()
        if not all_sent:
            msg_ = 'Could not send message to one or more recipients'
            raise can.CanOperationError(msg_)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # An unbounded receive queue (rx_queue_size 0) never blocks a sender, so a frame
        # may be taken from its deque without the queue's lock and its not_full wake-up:
        # Queue.put appends to that deque; the lockstep loop is one thread.
        self._rx_deque = self.queue.queue if self.queue.maxsize <= 0 else None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """The next frame or None, and whether it needs no more filtering.

        With no filters set (`set_filters(None)`), a frame matches: True is returned and
        `BusABC.recv` skips its `_matches_filters`; with filters, False (it applies them).
        """
        if timeout != 0.0:
            return super()._recv_internal(timeout)
        if not self._open:  # VirtualBus._check_if_open, inline
            msg = 'Cannot operate on a closed bus'
            raise can.CanOperationError(msg)
        waiting = self._rx_deque
        if waiting is None:  # a bounded queue: its own get, which wakes blocked senders
            try:
                return self.queue.get_nowait(), self.filters is None
            except queue.Empty:
                return None, False
        if waiting:
            try:
                return waiting.popleft(), self.filters is None
            except IndexError:  # taken by another thread since the test
                pass
        return None, False


def open_virtual_bus(channel: str, *, fd: bool, fast: bool = True, **kwargs: Any) -> can.BusABC:
    """A virtual bus on `channel` (timestamps preserved: no wall clock in the frames).

    Args:
        channel: the channel name (unique per run, so runs never cross).
        fd: CAN FD.
        fast: `LockstepVirtualBus` (True) or python-can's stock `virtual` interface.
        **kwargs: passed to the bus.
    """
    if fast:
        return LockstepVirtualBus(channel=channel, fd=fd, preserve_timestamps=True, **kwargs)
    return can.Bus(interface='virtual', channel=channel, fd=fd, preserve_timestamps=True,
                   **kwargs)


class TimedBus:
    """A python-can bus whose recv/send time is added to the runner's CAN stage."""

    __slots__ = ('_acc', '_bus', '_clock')

    def __init__(self, bus: can.BusABC, acc: list[int]) -> None:
        self._bus = bus
        self._acc = acc
        self._clock = time.perf_counter_ns

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The wrapped bus's recv, timed."""
        t0 = self._clock()
        msg = self._bus.recv(timeout)
        self._acc[0] += self._clock() - t0
        return msg

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """The wrapped bus's send, timed."""
        t0 = self._clock()
        self._bus.send(msg, timeout)
        self._acc[0] += self._clock() - t0

    def shutdown(self) -> None:
        """Shut the wrapped bus down."""
        self._bus.shutdown()
