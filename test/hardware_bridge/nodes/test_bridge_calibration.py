"""The scale calibration through the hardware_bridge node (distributed mode, mock in-process)."""

from __future__ import annotations

import time

import pytest

from biped_common.joints import CELL_NAMES
from hardware_bridge.calibration.calfile import (
    LoadCellCalibrationRecord,
    read_calibration_file,
    write_calibration_file,
)

DEADLINE_S = 60.0
FACTORS = {c: 0.9 if c.endswith('_left') else 1.1 for c in CELL_NAMES}


def node_with(ros_context, **params):
    from rclpy.parameter import Parameter

    from hardware_bridge.nodes.bridge_node import HardwareBridgeNode

    base = {'mock': True, 'publish_rate_hz': 50.0, 'command_timeout_s': 1.0,
            'command_publisher': '/test_probe'}
    return HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in (base | params).items()])


def test_the_node_loads_the_file_calibrates_on_the_service_and_saves(
        ros_context, ros_probe_class, ros_spinning, tmp_path):
    plain = node_with(ros_context)  # the mock's true calibration (the rig's)
    truth = LoadCellCalibrationRecord(tuple(plain.bridge.config.cell_names),
                                      plain.bridge.newtons_per_count, plain.bridge.offset_counts)
    mass = plain.rig.mock.config.robot.total_mass_kg
    plain.rig.close()
    plain.destroy_node()
    start = tmp_path / 'cells.yaml'
    write_calibration_file(start, LoadCellCalibrationRecord(
        truth.cell_names, tuple(g * FACTORS[c] for g, c in zip(
            truth.newtons_per_count, truth.cell_names, strict=True)), truth.offset_counts))
    node = node_with(ros_context, calibration_file=str(start),
                     **{'calibration.known_mass_kg': mass, 'calibration.stance_samples': 300})
    assert node.bridge.newtons_per_count[0] == pytest.approx(
        truth.newtons_per_count[0] * FACTORS[truth.cell_names[0]])
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node], 'single'):
        node.start()
        try:
            assert probe.wait_for(lambda: probe.count('load_cells') >= 10, DEADLINE_S)
            res = probe.trigger('/hardware_bridge/calibrate_scale')
            assert res.success, res.message
            assert probe.wait_for(lambda: node.bridge.scale_status.startswith('applied'),
                                  DEADLINE_S), node.bridge.scale_status
            for g, want in zip(node.bridge.newtons_per_count, truth.newtons_per_count,
                               strict=True):
                assert g == pytest.approx(want, rel=2e-3)
            t0 = time.monotonic()
            assert probe.wait_for(lambda: probe.diagnostics('hardware_bridge: bridge', t0),
                                  DEADLINE_S)
            diag = probe.diagnostics('hardware_bridge: bridge', t0)[-1]
            assert diag['calibration_method'] == 'scale' and diag['calibration_date_utc']
            saved = read_calibration_file(start, CELL_NAMES)  # saved over the file loaded
            assert saved.method == 'scale' and saved.details['rank'] == 11
        finally:
            node.stop()
