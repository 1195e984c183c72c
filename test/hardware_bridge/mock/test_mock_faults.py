"""Each injected fault shows in the frames as specified; bad fault specs are refused."""

from __future__ import annotations

import math

import pytest

from biped_common.joints import CELL_NAMES
from hardware_bridge.mock import FaultSpec, MockConfig, MockConfigError, MockHardware
from hardware_bridge.mock import default_layout as layout

DT = 0.001


def by_name(mock: MockHardware, frames) -> dict[str, object]:
    out = {}
    for _, msg in frames:
        spec = mock.codec.spec_by_id(msg.arbitration_id)
        out[spec.name if spec else f'0x{msg.arbitration_id:X}'] = msg
    return out


def signals(mock: MockHardware, msg) -> dict[str, int]:
    d = mock.codec.decode(msg)
    assert d is not None, mock.codec.counters.last_error
    return d.signals


def test_stuck_cell_freezes_its_count_while_the_others_move():
    fault = FaultSpec('stuck_cell', 'left_rear_left', start_s=0.0055, end_s=0.0105)
    mock = MockHardware(MockConfig(seed=2, faults=(fault,)))
    stuck, other = [], []
    for k in range(1, 16):
        adc = signals(mock, by_name(mock, mock.step(k * DT))['ADC_LOADCELLS'])
        stuck.append(adc['LC_L_RL'])
        other.append(adc['LC_L_FL'])
    assert len(set(stuck[5:10])) == 1, 'frozen from 5.5 ms to 10.5 ms'
    assert len(set(stuck[:6])) > 1 and len(set(stuck[10:])) > 1
    assert stuck[5] == stuck[5:10][0]
    assert len(set(other[5:10])) > 1, 'the noise still moves the other cells'


@pytest.mark.parametrize(('level', 'count'), [('zero', 0), ('full_scale', 65535)])
def test_dead_cell_reads_its_level_and_flags_overrange(quiet_config, level, count):
    fault = FaultSpec('dead_cell', 'right_front_right', start_s=0.002, level=level)
    mock = MockHardware(quiet_config.with_faults(fault))
    adc = signals(mock, by_name(mock, mock.step(DT))['ADC_LOADCELLS'])
    assert adc['LC_R_FR'] == 10052 and adc['ADC_STATUS'] == 0
    adc = signals(mock, by_name(mock, mock.step(2 * DT))['ADC_LOADCELLS'])
    assert adc['LC_R_FR'] == count
    assert adc['LC_R_FL'] == 10052
    assert adc['ADC_STATUS'] & 0x02
    assert mock.truth().cell_counts['right_front_right'] == 10052, 'truth is before faults'


def test_dead_encoder_freezes_while_the_joint_moves(quiet_config, make_command):
    fault = FaultSpec('dead_encoder', 'right_ankle_pitch', start_s=0.010)
    mock = MockHardware(quiet_config.with_faults(fault))
    cmd = make_command(mock, {'left_ankle_pitch': 15000, 'right_ankle_pitch': 15000})
    left, right = [], []
    for k in range(1, 40):
        enc = signals(mock, by_name(mock, mock.step(k * DT, cmd))['ENC_COUNTS'])
        left.append(enc['ENC_L_ANKLE_PITCH'])
        right.append(enc['ENC_R_ANKLE_PITCH'])
    assert left[-1] - left[9] > 10, 'the joint kept moving'
    assert len(set(right[9:])) == 1
    assert right[9] == left[9]
    assert mock.truth().encoder_counts['right_ankle_pitch'] == left[-1]


def test_dropped_sensor_frame_leaves_a_counter_gap(quiet_config):
    fault = FaultSpec('drop_frame', 'ENC_COUNTS', start_s=0.003, count=1)
    mock = MockHardware(quiet_config.with_faults(fault))
    seen = []
    for k in range(1, 7):
        frames = by_name(mock, mock.step(k * DT))
        assert 'ADC_LOADCELLS' in frames and 'DAC_ACK' in frames
        if 'ENC_COUNTS' in frames:
            seen.append(signals(mock, frames['ENC_COUNTS'])['ENC_COUNTER'])
    assert seen == [0, 1, 3, 4, 5]
    assert mock.faults.counts['drop_frame'] == 1


def test_delayed_frame_arrives_late_with_its_own_counter(quiet_config):
    fault = FaultSpec('delay_frame', 'ADC_LOADCELLS', start_s=0.002, count=1, delay_cycles=2)
    mock = MockHardware(quiet_config.with_faults(fault))
    per_cycle = []
    for k in range(1, 7):
        per_cycle.append([signals(mock, m)['ADC_COUNTER'] for _, m in mock.step(k * DT)
                          if m.arbitration_id == 0x100])
    assert per_cycle == [[0], [], [2], [1, 3], [4], [5]]


def test_delayed_command_is_applied_late(quiet_config, make_command):
    fault = FaultSpec('delay_frame', 'DAC_COMMAND', start_s=0.0015, count=1, delay_cycles=3)
    mock = MockHardware(quiet_config.with_faults(fault))
    mock.step(DT, make_command(mock, {'leg_swing': 10}, counter=1))
    acks = []
    for k in range(2, 7):
        frames = by_name(mock, mock.step(k * DT, make_command(mock, {}, counter=k)
                                         if k > 2 else make_command(mock, {'leg_swing': 77},
                                                                    counter=2)))
        acks.append(signals(mock, frames['DAC_ACK'])['DACACK_LAST_COMMAND'])
    # command 2 (leg_swing 77) is held 3 cycles: read at cycle 5, after command 5
    assert acks == [1, 3, 4, 2, 6]


@pytest.mark.parametrize(('board', 'message'), [('adc', 'ADC_LOADCELLS'),
                                                ('counter', 'ENC_COUNTS'),
                                                ('dac', 'DAC_ACK')])
def test_silent_board_sends_nothing_then_resumes(quiet_config, board, message):
    fault = FaultSpec('silent_board', board, start_s=0.003, end_s=0.006)
    mock = MockHardware(quiet_config.with_faults(fault))
    counters = []
    for k in range(1, 9):
        frames = by_name(mock, mock.step(k * DT))
        assert len(frames) == (2 if 3 <= k < 6 else 3)
        if message in frames:
            sig = signals(mock, frames[message])
            counters.append(next(v for s, v in sig.items() if s.endswith('_COUNTER')))
    assert counters == [0, 1, 2, 3, 4], 'the counter stops while silent'


def test_silent_classic_adc_board_mutes_all_its_frames():
    fault = FaultSpec('silent_board', 'adc', start_s=0.0)
    mock = MockHardware(MockConfig(layout=layout('classic'), faults=(fault,)))
    names = set(by_name(mock, mock.step(DT)))
    assert names == {'ENC_COUNTS_A', 'ENC_COUNTS_B', 'DAC_ACK'}


def test_corrupt_wrong_dlc_is_rejected_by_the_codec(quiet_config):
    fault = FaultSpec('corrupt_frame', 'ADC_LOADCELLS', start_s=0.0, count=1, mode='wrong_dlc')
    mock = MockHardware(quiet_config.with_faults(fault))
    frames = by_name(mock, mock.step(DT))
    bad = frames['ADC_LOADCELLS']
    assert len(bad.data) == 16 and bad.dlc == 16, 'FD 20 bytes -> the next FD length, 16'
    assert mock.codec.decode(bad) is None
    assert mock.codec.counters.wrong_length == 1
    assert len(by_name(mock, mock.step(2 * DT))['ADC_LOADCELLS'].data) == 20


def test_corrupt_wrong_dlc_classic_is_two_bytes_short():
    fault = FaultSpec('corrupt_frame', 'ENC_COUNTS_B', start_s=0.0, count=1, mode='wrong_dlc')
    mock = MockHardware(MockConfig(layout=layout('classic'), faults=(fault,)))
    assert len(by_name(mock, mock.step(DT))['ENC_COUNTS_B'].data) == 6


def test_corrupt_garbage_keeps_the_length_and_changes_the_bytes(quiet_config):
    fault = FaultSpec('corrupt_frame', 'ENC_COUNTS', start_s=0.002, count=1, mode='garbage')
    clean = MockHardware(quiet_config)
    mock = MockHardware(quiet_config.with_faults(fault))
    for k in (1, 2):
        good = by_name(clean, clean.step(k * DT))['ENC_COUNTS']
        got = by_name(mock, mock.step(k * DT))['ENC_COUNTS']
    assert len(got.data) == 16
    assert bytes(got.data) != bytes(good.data)


def test_corrupt_unknown_id_adds_a_frame(quiet_config):
    fault = FaultSpec('corrupt_frame', 'DAC_ACK', start_s=0.0, count=2, mode='unknown_id',
                      unknown_id=0x3AB)
    mock = MockHardware(quiet_config.with_faults(fault))
    frames = mock.step(DT)
    assert [m.arbitration_id for _, m in frames] == [0x100, 0x110, 0x201, 0x3AB]
    assert mock.codec.decode(frames[3][1]) is None
    assert mock.codec.counters.unknown_id == 1
    assert len(mock.step(2 * DT)) == 4 and len(mock.step(3 * DT)) == 3, 'count = 2'


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'kind': 'melt', 'target': 'x', 'start_s': 0.0}, 'unknown fault kind'),
    ({'kind': 'stuck_cell', 'target': 'left_toe', 'start_s': 0.0}, 'unknown cell'),
    ({'kind': 'dead_encoder', 'target': 'knee', 'start_s': 0.0}, 'unknown joint'),
    ({'kind': 'silent_board', 'target': 'imu', 'start_s': 0.0}, 'unknown board'),
    ({'kind': 'dead_cell', 'target': 'left_front_left', 'start_s': 1.0, 'end_s': 0.5},
     'must be after'),
    ({'kind': 'dead_cell', 'target': 'left_front_left', 'start_s': math.nan}, 'finite'),
    ({'kind': 'dead_cell', 'target': 'left_front_left', 'start_s': 0.0, 'level': 'high'},
     'level'),
    ({'kind': 'delay_frame', 'target': 'ENC_COUNTS', 'start_s': 0.0, 'delay_cycles': 0},
     'delay_cycles'),
    ({'kind': 'drop_frame', 'target': 'ENC_COUNTS', 'start_s': 0.0, 'count': -1}, 'count'),
    ({'kind': 'corrupt_frame', 'target': 'ENC_COUNTS', 'start_s': 0.0, 'mode': 'flip'},
     'mode'),
])
def test_bad_fault_specs_are_refused(kwargs, match):
    with pytest.raises(MockConfigError, match=match):
        FaultSpec(**kwargs)


@pytest.mark.parametrize(('fault', 'match'), [
    (FaultSpec('drop_frame', 'ENC_COUNTS_A', start_s=0.0), 'not in the layout'),
    (FaultSpec('corrupt_frame', 'DAC_COMMAND', start_s=0.0), 'only corrupts frames it sends'),
    (FaultSpec('corrupt_frame', 'DAC_ACK', start_s=0.0, mode='unknown_id', unknown_id=0x110),
     'used by the layout'),
])
def test_faults_that_do_not_fit_the_layout_are_refused(fault, match):
    with pytest.raises(MockConfigError, match=match):
        MockHardware(MockConfig(faults=(fault,)))


def test_all_cells_named_in_faults_exist():
    for cell in CELL_NAMES:
        assert FaultSpec('stuck_cell', cell, start_s=1.0).target == cell


def test_fault_counts_report_what_was_applied(quiet_config):
    config = quiet_config.with_faults(
        FaultSpec('stuck_cell', 'left_rear_left', start_s=0.003),
        FaultSpec('dead_encoder', 'leg_swing', start_s=0.004),
        FaultSpec('silent_board', 'dac', start_s=0.005))
    mock = MockHardware(config)
    for k in range(1, 7):
        mock.step(k * DT)
    assert mock.faults.counts['stuck_cell'] == 4
    assert mock.faults.counts['dead_encoder'] == 3
    assert mock.faults.counts['silent_board'] == 2
    assert mock.faults.counts['drop_frame'] == 0
