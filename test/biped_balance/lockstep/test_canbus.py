"""LockstepVirtualBus: python-can's virtual bus semantics, cheaper; the series unchanged."""

from __future__ import annotations

from dataclasses import replace

import can
import numpy as np
import pytest

from biped_balance.lockstep.canbus import LockstepVirtualBus, copy_message, open_virtual_bus
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario


def same_frame(a: can.Message, b: can.Message) -> bool:
    return (a.arbitration_id, a.is_extended_id, a.is_fd, a.dlc, bytes(a.data)) == (
        b.arbitration_id, b.is_extended_id, b.is_fd, b.dlc, bytes(b.data))


def test_interoperates_with_the_stock_virtual_bus() -> None:
    fast = open_virtual_bus('canbus-test-1', fd=True)
    stock = open_virtual_bus('canbus-test-1', fd=True, fast=False)
    try:
        assert isinstance(fast, LockstepVirtualBus) and not isinstance(stock,
                                                                      LockstepVirtualBus)
        msg = can.Message(arbitration_id=0x123, data=bytes(range(12)), is_fd=True,
                          is_extended_id=False, timestamp=1.5)
        fast.send(msg)
        got = stock.recv(0.0)
        assert same_frame(got, msg) and got.timestamp == 1.5 and got.is_rx
        assert got.channel == 'canbus-test-1' and got.data is not msg.data
        stock.send(msg)
        got = fast.recv(0.0)
        assert same_frame(got, msg) and fast.recv(0.0) is None and stock.recv(0.0) is None
        fast.set_filters([{'can_id': 0x7FF, 'can_mask': 0x7FF}])   # python-can's path
        stock.send(msg)
        assert fast.recv(0.0) is None
    finally:
        fast.shutdown()
        stock.shutdown()


def test_a_receiver_blocked_on_another_thread_is_woken_by_send() -> None:
    # the put is written out under the queue's mutex: it must still notify a waiting get
    import threading

    sender = open_virtual_bus('canbus-test-wake', fd=False)
    receiver = open_virtual_bus('canbus-test-wake', fd=False, fast=False)
    got: list[can.Message | None] = []
    waiting = threading.Event()

    def receive() -> None:
        waiting.set()
        got.append(receiver.recv(timeout=120.0))  # woken by the frame, not by the timeout

    thread = threading.Thread(target=receive, daemon=True)
    try:
        thread.start()
        assert waiting.wait(30.0)
        queue_ = receiver.queue
        for _ in range(3000):  # until the receiver waits in its queue's get
            with queue_.mutex:
                if getattr(queue_.not_empty, '_waiters', True):
                    break
            threading.Event().wait(0.01)
        sender.send(can.Message(arbitration_id=0x42, data=b'\x01', is_extended_id=False))
        thread.join(60.0)
        assert not thread.is_alive(), 'the blocked receiver was not woken by the frame'
        assert got and got[0] is not None and got[0].arbitration_id == 0x42
        assert queue_.unfinished_tasks == 1  # counted as Queue.put counts it
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_copy_message_is_equal_and_independent() -> None:
    msg = can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=[1, 2, 3],
                      timestamp=2.0, is_rx=False)
    c = copy_message(msg)
    assert c.equals(msg, timestamp_delta=None) and c is not msg
    c.data[0] = 9
    assert msg.data[0] == 1


def test_runner_series_identical_with_the_stock_interface() -> None:
    spec = replace(builtin_scenario('pilot-slope').runs[0], duration_s=0.8, hold_duration_s=0.3)
    a = LockstepRunner(spec, stage_timing=False).run()
    b = LockstepRunner(spec, stage_timing=False, fast_can=False).run()
    np.testing.assert_array_equal(a.series, b.series)


# -- back to back: the same operations on LockstepVirtualBus and on python-can's stock bus --

def _frame(i: int, *, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=(0x1ABCD00 if extended else 0x100) + i,
                       is_extended_id=extended, data=bytes([i, i + 1, i + 2]),
                       timestamp=0.5 + i, is_fd=False)


def _seen(got: can.Message | None) -> tuple | None:
    if got is None:
        return None
    return (got.arbitration_id, got.is_extended_id, bytes(got.data), got.timestamp,
            got.is_rx)


def _script(a: can.BusABC, b: can.BusABC) -> list:
    """A series of sends, receives and filter changes; what each receive returned."""
    out: list = []
    for i in range(3):
        a.send(_frame(i))
    out += [_seen(b.recv(0.0)) for _ in range(4)]          # three frames, then None
    out.append(_seen(a.recv(0.0)))                          # not its own frames
    b.set_filters([{'can_id': 0x101, 'can_mask': 0x7FF, 'extended': False}])
    for i in range(3):
        a.send(_frame(i))
    a.send(_frame(1, extended=True))
    # python-can's recv(0): a frame the filters drop is popped and None returned
    out += [_seen(b.recv(0.0)) for _ in range(5)]           # None, 0x101, None, None, None
    b.set_filters([{'can_id': 0x1ABCD01, 'can_mask': 0x1FFFFFFF, 'extended': True}])
    a.send(_frame(1, extended=True))
    out.append(_seen(b.recv(0.0)))
    b.set_filters(None)
    b.send(_frame(7))
    out.append(_seen(a.recv(0.05)))                         # a timeout with a frame waiting
    out.append(_seen(a.recv(0.01)))                         # a timeout with nothing
    return out


def _pair(channel: str, *, fast: bool, **kw) -> tuple[can.BusABC, can.BusABC]:
    return (open_virtual_bus(channel, fd=False, fast=fast, **kw),
            open_virtual_bus(channel, fd=False, fast=False, **kw))


def test_back_to_back_receives_and_filters_match_the_stock_bus() -> None:
    results = []
    for fast in (True, False):
        a, b = _pair(f'canbus-b2b-{fast}', fast=fast)
        try:
            results.append(_script(a, b))
            results.append(_script(b, a))      # the lockstep bus on the receiving side
        finally:
            a.shutdown()
            b.shutdown()
    assert results[0] == results[2] and results[1] == results[3]
    assert results[0][:4] == [(0x100 + i, False, bytes([i, i + 1, i + 2]), 0.5 + i, True)
                              for i in range(3)] + [None]
    assert results[0][4] is None and [f and f[0] for f in results[0][5:10]] == [
        None, 0x101, None, None, None]
    assert results[0][10][0] == 0x1ABCD01 and results[0][11][0] == 0x107
    assert results[0][12] is None


def test_back_to_back_receive_own_messages() -> None:
    seen = []
    for fast in (True, False):
        a, b = _pair(f'canbus-own-{fast}', fast=fast, receive_own_messages=True)
        try:
            a.send(_frame(3))
            own, other = a.recv(0.0), b.recv(0.0)
            seen.append((_seen(own)[:5], _seen(other)[:5], a.recv(0.0), b.recv(0.0)))
        finally:
            a.shutdown()
            b.shutdown()
    assert seen[0] == seen[1]
    assert seen[0][0][4] is False and seen[0][1][4] is True   # own frame is not rx


def test_back_to_back_a_full_receiver_and_a_shut_down_bus_raise() -> None:
    for fast in (True, False):
        a = open_virtual_bus(f'canbus-full-{fast}', fd=False, fast=fast)
        b = open_virtual_bus(f'canbus-full-{fast}', fd=False, fast=False, rx_queue_size=1)
        try:
            a.send(_frame(0), timeout=0.01)
            with pytest.raises(can.CanOperationError, match='one or more recipients'):
                a.send(_frame(1), timeout=0.01)
            assert _seen(b.recv(0.0))[0] == 0x100 and b.recv(0.0) is None
        finally:
            b.shutdown()
        a.shutdown()
        with pytest.raises(can.CanOperationError, match='closed bus'):
            a.send(_frame(0))
        with pytest.raises(can.CanOperationError, match='closed bus'):
            a.recv(0.0)
