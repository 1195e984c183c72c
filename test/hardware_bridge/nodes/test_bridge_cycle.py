"""BridgeCycle, the standalone bridge's cycle, stepped here without a process or ROS.

What the cycle process runs every period: the face's notifications (commands, the held
commander fault) applied at the start, the mock's boards, the bridge's cycle, the record.
Stepped at about 1 ms in real time (the cycle stamps its read with the clock); every wait
is bounded by a count of cycles, not a speed.
"""

from __future__ import annotations

import time

import pytest

from biped_balance.loop.bridge import BRIDGE_REQUESTS, BridgeCycle, bridge_fields
from biped_balance.loop.ipc import RecordLayout
from biped_common.joints import CELL_NAMES, JOINT_NAMES

EFFORT = (0.0, 0.0, 0.2, 0.2, 0.0, 0.0)
#: Cycles a state may take to show (a loaded machine stalls the loop: a bound, not a speed).
BOUND = 3000


@pytest.fixture
def cycle(tolerant_bridge):
    c = BridgeCycle(str(tolerant_bridge), command_timeout_s=1.0,
                    mock_config_file='mock_hardware.yaml')
    c.open(time.monotonic())
    yield c
    if not c.shutdown_done:
        c.shutdown()


def step_until(c: BridgeCycle, done, command: bool = True) -> bool:
    for _ in range(BOUND):
        if command:
            assert c.request('command', (time.monotonic(), JOINT_NAMES, EFFORT)) is None
        c.step(time.monotonic())
        if done(c.last):
            return True
        time.sleep(0.001)
    return False


def record(c: BridgeCycle):
    layout = RecordLayout(bridge_fields(len(JOINT_NAMES), len(CELL_NAMES)))
    assert tuple(layout.by_name) == tuple(c.layout.by_name)
    rec = layout.empty()
    c.pack_into(rec)
    return rec


def test_commands_torque_the_held_fault_and_its_release_shutdown(cycle):
    c = cycle
    applied = step_until(c, lambda out: out.torque_enabled and out.joint_state.effort[2] > 0.1)
    assert applied, c.last.faults
    rec = record(c)
    assert rec['torque_enabled'] == 1 and rec['commands_applied'] == c.commands_applied > 0
    assert rec['sample_to_command_ns'] > 0  # the command's age at its D/A write
    assert rec['joint_effort_nm'][2] == pytest.approx(c.last.joint_state.effort[2])
    assert RecordLayout.text(rec['latched_fault']) == ''
    # the tare is refused with the core's reason (torque on)
    reason = c.request('tare', None)
    assert isinstance(reason, str) and reason
    assert c.request('warp', None) == "unknown request 'warp'"
    assert set(BRIDGE_REQUESTS) == {'reset', 'tare', 'calibrate_scale', 'clear_stances',
                                    'snapshot'}
    # a scale stance is refused too, with the core's reason (torque on)
    reason = c.request('calibrate_scale', {'mass_kg': 4.0, 'cop_in_base_m': (0.0, 0.0),
                                           'n_samples': 10, 'sole_y_m': 0.075})
    assert isinstance(reason, str) and 'torque' in reason, reason
    # the commanding node's FAULT: held, zero torque, latched, although commands go on
    fault = 'commander_fault: /balance reports FAULT (fall: test)'
    assert c.request('hold_fault', fault) is None
    assert step_until(c, lambda out: not out.torque_enabled)
    rec = record(c)
    assert RecordLayout.text(rec['held_fault']) == fault
    assert RecordLayout.text(rec['latched_fault']) == fault
    assert rec['fault_latched'] == 1 and rec['sample_to_command_ns'] == 0
    # its release (the node was reset): the latch of that fault is reset, torque again
    assert c.request('hold_fault', '') is None
    assert step_until(c, lambda out: out.torque_enabled)
    assert c.bridge.latched_fault == '' and c.bridge.held_fault == ''
    # no command any more: stale after command_timeout_s, zero torque, latched
    assert step_until(c, lambda out: not out.torque_enabled, command=False)
    assert c.bridge.latched_fault.startswith('command_stale'), c.bridge.latched_fault
    assert c.request('reset', None) is None  # accepted; refused by the core while stale
    c.shutdown()
    assert c.bridge.diagnostics().shutdown_frames_sent > 0


def test_a_snapshot_without_an_event_pipe_is_refused(cycle):
    assert cycle.request('snapshot', 1) == 'snapshot: no event pipe'
    sent = []
    cycle.bind_events(lambda kind, text: sent.append((kind, text)) or True)
    assert sent[0][0] == 'hello' and '"rclpy_imported"' in sent[0][1]
    assert cycle.request('snapshot', 2) is None
    assert [k for k, _ in sent[1:]] and all(k == 'snapshot' for k, _ in sent[1:])


def test_a_stored_calibration_is_used_and_the_stance_requests_are_checked(tolerant_bridge):
    """The face's calibration_file record is the cycle's from the start; bad stances refused."""
    from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord

    plain = BridgeCycle(str(tolerant_bridge), mock_config_file='mock_hardware.yaml')
    b = plain.bridge
    stored = LoadCellCalibrationRecord(tuple(b.config.cell_names),
                                       tuple(g * 1.1 for g in b.newtons_per_count),
                                       b.offset_counts, '2026-01-01T00:00:00Z', 'scale')
    plain.rig.close()
    c = BridgeCycle(str(tolerant_bridge), mock_config_file='mock_hardware.yaml',
                    calibration=stored)
    c.open(time.monotonic())
    try:
        lc = c.snapshot()['load_cells']
        assert lc['record'].newtons_per_count == pytest.approx(stored.newtons_per_count)
        assert c.snapshot()['calibration']['cell_newtons_per_count'] == pytest.approx(
            list(stored.newtons_per_count))
        assert 'needs {mass_kg' in c.request('calibrate_scale', None)
        assert 'mass on the cells > 0' in c.request('calibrate_scale', {
            'mass_kg': -1.0, 'cop_in_base_m': None, 'n_samples': 10, 'sole_y_m': 0.075})
        assert c.request('clear_stances', None) is None
        assert not c.snapshot()['load_cells']['stance_active']
    finally:
        c.shutdown()
