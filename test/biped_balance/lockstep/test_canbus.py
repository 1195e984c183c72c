"""LockstepVirtualBus: python-can's virtual bus semantics, cheaper; the series unchanged."""

from __future__ import annotations

from dataclasses import replace

import can
import numpy as np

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
