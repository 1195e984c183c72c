"""python-can's `virtual` bus with a cheaper frame copy and receive, for the lockstep loop."""

from __future__ import annotations

import time
from typing import Any

import can
from can.interfaces.virtual import VirtualBus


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
    is seen); what differs: a frame is copied field by field instead of `deepcopy`
    (4.4 -> 0.3 us here) and `recv(timeout=0)` pops the queue without the blocking
    `Queue.get` (and its `Empty` exception when nothing waits). Meant for one thread (the
    lockstep loop); with filters set, or a timeout, it falls back to python-can's `recv`.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of `msg` to every other bus of the channel."""
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        for bus_queue in self.channel:
            if bus_queue is own and not self.receive_own_messages:
                continue
            c = copy_message(msg)
            c.timestamp = timestamp
            c.channel = self.channel_id
            c.is_rx = bus_queue is not own
            bus_queue.put_nowait(c)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame, or None; non-blocking fast path for timeout 0 without filters."""
        if timeout != 0.0 or self._filters is not None:
            return super().recv(timeout)
        self._check_if_open()
        waiting = self.queue.queue
        return waiting.popleft() if waiting else None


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
