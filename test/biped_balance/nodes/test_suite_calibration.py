"""The load-cell calibration through the composed suite: file at start, services, file out.

The mock stands still on flat ground with the torque off (auto_start false: INIT); the
bridge starts from a calibration file whose gains are the mock's true ones off by +/-10 %.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from biped_balance.lockstep.scenarios import RunSpec
from biped_balance.loop import build_cycle, lockstep_spec
from biped_common.joints import CELL_NAMES
from biped_common.messages import read_json_string
from hardware_bridge.calibration.calfile import (
    CalibrationFileError,
    LoadCellCalibrationRecord,
    read_calibration_file,
    write_calibration_file,
)

STILL = RunSpec(name='still', description='flat ground, standing still', duration_s=600.0)
FACTORS = {c: 1.1 if '_front_' in c else 0.9 for c in CELL_NAMES}


def true_calibration() -> LoadCellCalibrationRecord:
    """The mock's true gains and offsets (the bridge calibrated on it)."""
    cycle, rig = build_cycle(lockstep_spec(STILL))
    try:
        return LoadCellCalibrationRecord(tuple(rig.config.cell_names),
                                         rig.bridge.newtons_per_count, rig.bridge.offset_counts)
    finally:
        cycle.close()


@pytest.fixture(scope='module')
def calibrated(module_ros_context, ros_probe_class, ros_spinning, tolerant_bridge,
               tmp_path_factory):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    truth = true_calibration()
    tmp = tmp_path_factory.mktemp('cal')
    start_file = tmp / 'start.yaml'
    off = LoadCellCalibrationRecord(truth.cell_names, tuple(
        g * FACTORS[c] for g, c in zip(truth.newtons_per_count, truth.cell_names, strict=True)),
        truth.offset_counts, '2026-01-01T00:00:00+00:00', 'scale')
    write_calibration_file(start_file, off)
    save_file = tmp / 'saved.yaml'
    s = BalanceSuite(context=module_ros_context, run_spec=STILL, parameter_overrides=[
        Parameter('publish_rate_hz', value=50.0)], node_overrides={
            'hardware_bridge': [Parameter('composed_command_timeout_s', value=0.5),
                                Parameter('config_file', value=str(tolerant_bridge)),
                                Parameter('calibration_file', value=str(start_file)),
                                Parameter('calibration_save_file', value=str(save_file))],
            'balance': [Parameter('max_clock_step_s', value=0.5),
                        Parameter('auto_start', value=False)]})
    probe = ros_probe_class(module_ros_context)
    with ros_spinning(module_ros_context, [*s.nodes, probe.node]):
        s.start()
        yield s, probe, truth, off, save_file
        s.stop()


def snapshot(s) -> dict:
    snap = s.link.snapshot()
    assert isinstance(snap, dict), snap
    return snap


def test_the_file_is_loaded_at_start_and_shown_in_run_info(calibrated):
    s, probe, _truth, off, _ = calibrated
    lc = snapshot(s)['load_cells']
    assert lc['record'].newtons_per_count == pytest.approx(off.newtons_per_count)
    assert probe.wait_for(lambda: probe.count('run_info') >= 1, 10.0)
    info = read_json_string(probe.last('run_info'))['load_cell_calibration']
    assert info['date_utc'] == '2026-01-01T00:00:00+00:00' and info['file'].endswith('start.yaml')


def test_calibrate_scale_needs_the_mass_then_corrects_the_gains_and_writes_the_file(calibrated):
    s, probe, truth, _off, save_file = calibrated
    res = probe.trigger('/hardware_bridge/calibrate_scale')
    assert not res.success and 'calibration.known_mass_kg' in res.message
    results = probe.set_parameters('/hardware_bridge', {'calibration.known_mass_kg': 4.12,
                                                        'calibration.stance_samples': 500})
    assert all(r.successful for r in results)
    res = probe.trigger('/hardware_bridge/calibrate_scale')
    assert res.success, res.message
    assert probe.wait_for(lambda: snapshot(s)['load_cells']['status'].startswith('applied'),
                          30.0), snapshot(s)['load_cells']['status']
    got = snapshot(s)['load_cells']['record']
    assert got.method == 'scale' and got.details['rank'] == 11
    for g, want in zip(got.newtons_per_count, truth.newtons_per_count, strict=True):
        assert g == pytest.approx(want, rel=2e-3)
    assert probe.wait_for(save_file.exists, 10.0)
    back = read_calibration_file(save_file, CELL_NAMES)
    assert back.method == 'scale' and back.newtons_per_count == pytest.approx(
        got.newtons_per_count)
    # run_info again, and /diagnostics with the date and values
    assert probe.wait_for(lambda: probe.count('run_info') >= 2, 10.0)
    info = read_json_string(probe.last('run_info'))['load_cell_calibration']
    assert info['method'] == 'scale' and info['date_utc'] == got.date_utc
    t0 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics(': bridge', t0), 5.0)
    d = probe.diagnostics(': bridge', t0)[-1]
    assert d['calibration_date_utc'] == got.date_utc and d['calibration_method'] == 'scale'


def test_calibrate_scale_is_refused_while_the_torque_is_on(calibrated):
    s, probe, _truth, _off, _ = calibrated
    assert probe.trigger('/balance/start').success
    assert probe.wait_for(lambda: s.state in ('hold', 'balance'), 10.0)
    time.sleep(0.1)
    res = probe.trigger('/hardware_bridge/calibrate_scale')
    assert not res.success and 'torque is enabled' in res.message, res.message


def test_a_missing_or_malformed_calibration_file_stops_the_start_with_the_reason(
        module_ros_context, tmp_path: Path):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    bad = tmp_path / 'bad.yaml'
    bad.write_text('format: something else\n')
    for path, match in ((tmp_path / 'none.yaml', 'does not exist'), (bad, 'format must be')):
        with pytest.raises(CalibrationFileError, match=match):
            BalanceSuite(context=module_ros_context, run_spec=STILL, node_overrides={
                'hardware_bridge': [Parameter('calibration_file', value=str(path))]})
    assert bad.read_text() == 'format: something else\n'
