"""Sensor realism: noise statistics, cell deviations, clipping, D/A resolution, truth vs frames."""

from __future__ import annotations

import statistics
from dataclasses import replace

import numpy as np
import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.mock import LoadCellParams, MockConfig, MockHardware
from hardware_bridge.mock.frames import cell_signal

DT = 0.001


def adc_counts(mock: MockHardware, frames) -> dict[str, int]:
    for _, msg in frames:
        d = mock.codec.decode(msg)
        if d is not None and d.name == 'ADC_LOADCELLS':
            return {c: d.signals[cell_signal(c)] for c in CELL_NAMES}
    raise AssertionError('no ADC frame')


def test_load_cell_noise_statistics():
    mock = MockHardware(MockConfig(seed=3))
    ideal = mock.expected_counts(mock.truth().cell_force_n.values())
    samples = np.array([list(adc_counts(mock, mock.step(k * DT)).values())
                        for k in range(1, 1501)], dtype=float)
    # at rest on flat ground with zero torque: only the noise moves the counts
    assert mock.truth().sagittal.dtheta_radps == 0.0
    err = samples - np.array(ideal)
    assert np.abs(err.mean(axis=0)).max() < 2.5          # 20/sqrt(1500) = 0.5 counts
    assert err.std(axis=0) == pytest.approx(np.full(8, 20.0), rel=0.1)
    assert np.all(samples == np.round(samples)), 'integer counts'
    # cells are independent
    corr = np.corrcoef(err.T)
    assert np.abs(corr - np.eye(8)).max() < 0.12


def test_per_cell_offset_and_gain_deviate_seeded():
    a = MockHardware(MockConfig(seed=1))
    b = MockHardware(MockConfig(seed=1))
    c = MockHardware(MockConfig(seed=2))
    assert a.adc.offsets_counts == b.adc.offsets_counts
    assert a.adc.offsets_counts != c.adc.offsets_counts
    dev = np.array(a.adc.offsets_counts) - 5000.0
    assert np.all(np.abs(dev) < 5 * 40) and np.all(dev != 0.0)
    gains = np.array(a.adc.gains_counts_per_n)
    assert np.all(np.abs(gains / 1000.0 - 1.0) < 5 * 0.005) and len(set(gains)) == 8
    # same seed, same frames byte for byte
    fa = [bytes(m.data) for k in range(1, 4) for _, m in a.step(k * DT)]
    fb = [bytes(m.data) for k in range(1, 4) for _, m in b.step(k * DT)]
    assert fa == fb


def test_counts_clip_at_full_scale_and_flag_overrange(quiet_config):
    config = replace(quiet_config, load_cells=LoadCellParams(
        offset_counts=62000.0, offset_spread_counts=0.0, gain_spread=0.0, noise_std_counts=0.0))
    mock = MockHardware(config)
    frames = mock.step(DT)
    counts = adc_counts(mock, frames)
    assert set(counts.values()) == {65535}, '62000 + 5052 counts clip'
    status = mock.codec.decode(frames[0][1]).signals['ADC_STATUS']
    assert status & 0x02


def test_dac_resolution_drops_low_bits(quiet_config, make_command):
    config = replace(quiet_config, motors=replace(quiet_config.motors, dac_bits=12,
                                                  actuation_delay_cycles=0))
    mock = MockHardware(config)
    mock.step(DT, make_command(mock, {'left_ankle_roll': 1000, 'right_ankle_roll': -1000}))
    t = mock.truth()
    k = mock.drive.nm_per_code[JOINT_NAMES.index('left_ankle_roll')]
    assert t.motor_torque_nm['left_ankle_roll'] == pytest.approx(992 * k)    # 1000 & ~15
    assert t.motor_torque_nm['right_ankle_roll'] == pytest.approx(-1008 * k)  # floor to 16
    assert mock.drive.effective_code(32767) == 32752


def test_encoder_quantisation_is_one_count(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    cmd = make_command(mock, {'left_ankle_pitch': 12000, 'right_ankle_pitch': 12000})
    k_rad = mock.encoders.counts_per_rad[JOINT_NAMES.index('left_ankle_pitch')]
    errors = []
    for k in range(1, 80):
        frames = mock.step(k * DT, cmd)
        enc = mock.codec.decode(frames[1][1]).signals['ENC_L_ANKLE_PITCH']
        q = mock.truth().joint_angle_rad['left_ankle_pitch']
        errors.append((enc - 1000) - q * k_rad)
    assert max(abs(e) for e in errors) <= 1.0
    assert max(errors) - min(errors) > 0.5, 'the quantisation error varies as it moves'


def test_ground_truth_is_consistent_with_the_frames():
    mock = MockHardware(MockConfig(seed=5))
    positions = mock.physics.cell_positions_m
    for k in range(1, 21):
        counts = adc_counts(mock, mock.step(k * DT))
    truth = mock.truth()
    assert truth.cell_counts == counts
    forces = [(counts[c] - o) / g for c, o, g in zip(CELL_NAMES, mock.adc.offsets_counts,
                                                     mock.adc.gains_counts_per_n, strict=True)]
    for cell, f in zip(CELL_NAMES, forces, strict=True):
        assert f == pytest.approx(truth.cell_force_n[cell], abs=0.1)   # 5 sigma of noise
    total = sum(forces)
    assert total == pytest.approx(truth.total_force_n, abs=0.2)
    cop_x = sum(f * p[0] for f, p in zip(forces, positions, strict=True)) / total
    cop_y = sum(f * p[1] for f, p in zip(forces, positions, strict=True)) / total
    assert cop_x == pytest.approx(truth.cop_in_base_m[0], abs=2e-3)
    assert cop_y == pytest.approx(truth.cop_in_base_m[1], abs=2e-3)
    assert truth.cop_in_left_sole_m == pytest.approx((0.0, 0.0), abs=1e-9)
    assert statistics.pstdev(forces) < 0.1
