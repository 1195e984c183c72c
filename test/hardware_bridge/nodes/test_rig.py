"""The rig's mock after a long stall of its caller: lost frames, never one frame of many periods."""

from __future__ import annotations

import dataclasses

from biped_balance.lockstep.canbus import open_virtual_bus
from biped_balance.lockstep.scenarios import builtin_scenario
from hardware_bridge.bridge import load_bridge_config
from hardware_bridge.nodes.rig import Rig


def make_rig() -> Rig:
    spec = builtin_scenario('push').runs[0]  # the push moves the ankles
    config = dataclasses.replace(load_bridge_config(), command_timeout_s=1.0)
    return Rig(config, spec.mock_config(),
               open_virtual=lambda channel, fd: open_virtual_bus(channel, fd=fd))


def test_a_stall_beyond_the_catch_up_shows_as_lost_frames_not_an_encoder_jump():
    rig = make_rig()
    try:
        bridge, mock = rig.bridge, rig.mock
        t0 = 100.0
        bridge.open(t0)
        per_period = None
        k = 0
        for k in range(1, 3000):  # to the push (ankles moving)
            rig.mock_cycle(t0 + k * 1e-3)
            bridge.receive(t0 + k * 1e-3)
            bridge.clear_command()
            bridge.transmit()
            per_period = mock.stats.frames_sent / mock.stats.cycles
        sent_before = mock.stats.frames_sent
        stall = 60  # periods: 49 beyond the 10-period catch-up
        now = t0 + (k + stall) * 1e-3
        rig.mock_cycle(now)
        assert mock.stats.frames_lost == round(per_period * (stall - 1 - 10))
        assert mock.stats.frames_sent - sent_before == round(per_period * 11)
        faults: list[str] = []
        for j in range(1, 6):  # the bridge reads the backlog over the next cycles
            out = bridge.receive(now)
            faults += out.faults
            bridge.clear_command()
            bridge.transmit()
            rig.mock_cycle(now + j * 1e-3)
            now += 1e-3
        assert not [f for f in faults if f.startswith('encoder_jump')], faults
        d = bridge.diagnostics()
        # the gap is seen: beyond max_counter_gap a frame is refused, then the counter resyncs
        assert sum(d.counter_rejects.values()) + sum(d.frames_lost.values()) > 0
    finally:
        rig.close()


def test_skip_refuses_no_periods_and_a_mock_without_buses():
    import pytest

    from hardware_bridge.mock import MockHardware

    rig = make_rig()
    try:
        with pytest.raises(ValueError, match='periods must be >= 1'):
            rig.mock.skip(0.01, 0)
    finally:
        rig.close()
    with pytest.raises(ValueError, match='needs buses'):
        MockHardware(builtin_scenario('push').runs[0].mock_config()).skip(0.01, 3)


def _stalled_between_mock_and_read(catch_up: bool, stall: int = 20, every: int = 3,
                                   before: int = 0) -> tuple:
    """The bridge node's cycle (mock, then the read's time, then the read) on a fake clock.

    Every `every`-th cycle the thread stalls `stall` periods after the mock ran (a loaded
    machine preempting it between the two), and `before` periods before the mock ran too
    (0: on time): faults and counter rejects of 400 cycles.
    """
    from hardware_bridge.mock import load_mock_config

    config = dataclasses.replace(load_bridge_config(), command_timeout_s=1.0)
    rig = Rig(config, load_mock_config(),
              open_virtual=lambda channel, fd: open_virtual_bus(channel, fd=fd))
    try:
        t = 100.0
        rig.bridge.open(t)
        faults: list[str] = []
        for k in range(400):
            stalled = k > 50 and k % every == 0
            t += (before if stalled and before else 1) * 1e-3
            rig.mock_cycle(t)
            if stalled:
                t += (stall - 1) * 1e-3
            if catch_up:
                rig.mock_catch_up(t + 2e-5)
            faults += rig.bridge.cycle(t + 2e-5).faults
        return faults, dict(rig.bridge.diagnostics().counter_rejects)
    finally:
        rig.close()


def test_a_stall_between_the_mock_and_the_read_is_a_late_cycle_not_a_second_sender():
    # what the node did before the catch-up: the frames of each stall came a cycle late,
    # their counters jumped, and four of them in 16 cycles read as a forger
    faults, rejects = _stalled_between_mock_and_read(catch_up=False)
    assert any(f.startswith('counter_conflict') for f in faults) and rejects['ADC_LOADCELLS']
    faults, rejects = _stalled_between_mock_and_read(catch_up=True)
    assert not any(f.startswith(('counter_conflict', 'encoder_jump', 'rx_backlog'))
                   for f in faults), sorted({f.split(':')[0] for f in faults})
    assert set(rejects.values()) == {0}, rejects
    # stalled before the mock too (its own catch-up ran first: two counter jumps in one
    # read, within the missed periods in all): the read's backlog stays within the bridge's
    # per-cycle bound, and neither jump is a reject
    faults, rejects = _stalled_between_mock_and_read(catch_up=True, before=30)
    assert not any(f.startswith(('counter_conflict', 'encoder_jump', 'rx_backlog'))
                   for f in faults), sorted({f.split(':')[0] for f in faults})
    assert set(rejects.values()) == {0}, rejects


def test_catch_up_runs_nothing_within_the_period_the_mock_last_ran():
    rig = make_rig()
    try:
        rig.mock_catch_up(5.0)  # before the first mock_cycle: nothing to catch up
        assert rig.mock_origin_s is None
        rig.mock_cycle(10.0)
        cycles = rig.mock.stats.cycles
        rig.mock_catch_up(10.0009)
        assert rig.mock.stats.cycles == cycles
        rig.mock_catch_up(10.003)  # three periods on: the boards sent three times
        assert rig.mock.stats.cycles == cycles + 3
    finally:
        rig.close()
