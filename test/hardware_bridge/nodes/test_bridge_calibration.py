"""The scale calibration through the hardware_bridge node (distributed mode).

The cycle, with the mock robot, runs in a process of its own; the face asks it and reads
its snapshots.
"""

from __future__ import annotations

import time

import pytest

from biped_common.joints import CELL_NAMES
from hardware_bridge.calibration.calfile import (
    CalibrationFileError,
    LoadCellCalibrationRecord,
    read_calibration_file,
    write_calibration_file,
)

DEADLINE_S = 60.0
FACTORS = {c: 0.9 if c.endswith('_left') else 1.1 for c in CELL_NAMES}


def node_with(ros_context, **params):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.bridge import HardwareBridgeNode

    base = {'mock': True, 'publish_rate_hz': 50.0, 'command_timeout_s': 1.0,
            'command_publisher': '/test_probe'}
    return HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in (base | params).items()])


def mock_truth() -> tuple[LoadCellCalibrationRecord, float]:
    """The mock's true calibration (the rig's bridge on it) and the robot's mass, kg."""
    from biped_balance.lockstep.canbus import open_virtual_bus
    from hardware_bridge.bridge import load_bridge_config
    from hardware_bridge.mock import load_mock_config
    from hardware_bridge.nodes.rig import Rig

    rig = Rig(load_bridge_config(), load_mock_config(),
              open_virtual=lambda channel, fd: open_virtual_bus(channel, fd=fd))
    try:
        b = rig.bridge
        truth = LoadCellCalibrationRecord(tuple(b.config.cell_names), b.newtons_per_count,
                                          b.offset_counts)
        return truth, rig.mock.config.robot.total_mass_kg
    finally:
        rig.close()


def load_cells(node) -> dict:
    """The cycle's load-cell calibration (its snapshot)."""
    snap = node.link.snapshot(timeout_s=10.0)
    assert not isinstance(snap, str), snap
    return snap['load_cells']


def test_the_node_loads_the_file_calibrates_on_the_service_and_saves(
        ros_context, ros_probe_class, ros_spinning, tmp_path):
    truth, mass = mock_truth()
    start = tmp_path / 'cells.yaml'
    write_calibration_file(start, LoadCellCalibrationRecord(
        truth.cell_names, tuple(g * FACTORS[c] for g, c in zip(
            truth.newtons_per_count, truth.cell_names, strict=True)), truth.offset_counts))
    node = node_with(ros_context, calibration_file=str(start),
                     **{'calibration.known_mass_kg': mass, 'calibration.stance_samples': 300})
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node], 'single'):
        node.start()
        try:
            # the cycle process uses the file's gains
            assert load_cells(node)['record'].newtons_per_count[0] == pytest.approx(
                truth.newtons_per_count[0] * FACTORS[truth.cell_names[0]])
            assert probe.wait_for(lambda: probe.count('load_cells') >= 10, DEADLINE_S)
            res = probe.trigger('/hardware_bridge/calibrate_scale')
            assert res.success, res.message
            assert probe.wait_for(lambda: load_cells(node)['status'].startswith('applied'),
                                  DEADLINE_S), load_cells(node)['status']
            for g, want in zip(load_cells(node)['record'].newtons_per_count,
                               truth.newtons_per_count, strict=True):
                assert g == pytest.approx(want, rel=2e-3)
            t0 = time.monotonic()
            assert probe.wait_for(lambda: probe.diagnostics('hardware_bridge: bridge', t0),
                                  DEADLINE_S)
            diag = probe.diagnostics('hardware_bridge: bridge', t0)[-1]
            assert diag['calibration_method'] == 'scale' and diag['calibration_date_utc']
            saved = read_calibration_file(start, CELL_NAMES)  # saved over the file loaded
            assert saved.method == 'scale' and saved.details['rank'] == 11
            res = probe.trigger('/hardware_bridge/clear_calibration_stances')
            assert res.success, res.message
            assert load_cells(node)['stances'] == 0
        finally:
            node.stop()


def test_the_service_answers_with_the_refusal_reason(ros_context, ros_probe_class,
                                                     ros_spinning):
    node = node_with(ros_context)  # calibration.known_mass_kg not set
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node], 'single'):
        node.start()
        try:
            res = probe.trigger('/hardware_bridge/calibrate_scale')
            assert not res.success and 'calibration.known_mass_kg' in res.message
            assert probe.wait_for(lambda: probe.count('load_cells') >= 10, DEADLINE_S)
            node.set_parameters([_param('calibration.known_mass_kg', 1000.0)])
            res = probe.trigger('/hardware_bridge/calibrate_scale')  # the core's refusal
            assert not res.success and 'measured load' in res.message, res.message
            assert not load_cells(node)['stance_active']
        finally:
            node.stop()


def _param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def test_a_missing_or_malformed_file_stops_the_start_and_writes_nothing(ros_context, tmp_path):
    missing = tmp_path / 'none.yaml'
    with pytest.raises(CalibrationFileError, match=r'none\.yaml'):
        node_with(ros_context, calibration_file=str(missing))
    assert not missing.exists()
    bad = tmp_path / 'bad.yaml'
    bad.write_text('load_cells: [1, 2\n')
    with pytest.raises(CalibrationFileError, match=r'bad\.yaml'):
        node_with(ros_context, calibration_file=str(bad))
    assert bad.read_text() == 'load_cells: [1, 2\n'
