"""Faults as values: golden texts per kind, parsing back, the latch, pickling, the kind filter."""

from __future__ import annotations

import copy
import json
import pickle
from pathlib import Path

import pytest

from balance_controller.supervisor import controller_faults
from biped_common.faults import (
    COMMAND_FAULT_KINDS,
    LOAD_CELL_FAULT_KINDS,
    Fault,
    FaultKind,
    FaultSource,
    as_fault,
)

K = FaultKind
DOCS = Path(__file__).resolve().parents[2] / 'docs'

#: One fault of each kind, its detail as the bridge / guard / supervisor write it, and the
#: text users read (logs, /diagnostics, balance/state, run_info): unchanged by the values.
GOLDEN = [
    (K.CLOCK_STALLED, 'cycle time 0.001 s does not advance past the previous 0.002 s',
     'clock_stalled: cycle time 0.001 s does not advance past the previous 0.002 s'),
    (K.CYCLE_LATE, '50.0 ms since the previous cycle (49 periods missed) > command timeout '
     '5.0 ms: the D/A outputs were held that long',
     'cycle_late: 50.0 ms since the previous cycle (49 periods missed) > command timeout '
     '5.0 ms: the D/A outputs were held that long'),
    (K.BUS_DOWN, 'can0 (reopen in 20 ms): can0: open failed: OSError: no such device',
     'bus_down: can0 (reopen in 20 ms): can0: open failed: OSError: no such device'),
    (K.BUS_ERROR, 'can0 send DAC_COMMAND: CanOperationError: Transmit buffer full',
     'bus_error: can0 send DAC_COMMAND: CanOperationError: Transmit buffer full'),
    (K.RX_BACKLOG, 'can0 has more than 64 frames waiting',
     'rx_backlog: can0 has more than 64 frames waiting'),
    (K.FOREIGN_COMMAND, 'DAC_COMMAND x1 received from another sender (the bridge alone sends '
     'this id)', 'foreign_command: DAC_COMMAND x1 received from another sender (the bridge '
     'alone sends this id)'),
    (K.FRAME_SILENT, 'ENC_COUNTS unheard for 6 cycles',
     'frame_silent: ENC_COUNTS unheard for 6 cycles'),
    (K.BOARD_SILENT, 'AD1 never heard in 6 cycles', 'board_silent: AD1 never heard in 6 cycles'),
    (K.BOARD_FAULT, 'AD1 status 0x01 in ADC_LOADCELLS',
     'board_fault: AD1 status 0x01 in ADC_LOADCELLS'),
    (K.SENSORS_NOT_READY, "waiting for ['ADC_LOADCELLS', 'ENC_COUNTS']",
     "sensors_not_ready: waiting for ['ADC_LOADCELLS', 'ENC_COUNTS']"),
    (K.COUNTER_CONFLICT, 'ENC_COUNTS counters rejected in 4 of the last 9 cycles (<= 100): a '
     'second sender on this id?', 'counter_conflict: ENC_COUNTS counters rejected in 4 of the '
     'last 9 cycles (<= 100): a second sender on this id?'),
    (K.ENCODER_JUMP, 'left_ankle_pitch jumped 900 counts (> 179 in 1 sample period(s)) in '
     'ENC_COUNTS (frame dropped)', 'encoder_jump: left_ankle_pitch jumped 900 counts (> 179 in '
     '1 sample period(s)) in ENC_COUNTS (frame dropped)'),
    (K.ENCODER_FROZEN, 'right_ankle_pitch unchanged for 100 samples while left_ankle_pitch moved '
     'through a range of 50 counts', 'encoder_frozen: right_ankle_pitch unchanged for 100 '
     'samples while left_ankle_pitch moved through a range of 50 counts'),
    (K.LOAD_CELL_DEAD, 'right_front_left at 65534 counts for 3 samples (rail zones <= 64, '
     '>= 65471)', 'load_cell_dead: right_front_left at 65534 counts for 3 samples (rail zones '
     '<= 64, >= 65471)'),
    (K.LOAD_CELL_STUCK, 'left_rear_right frozen at 9000 counts for 50 samples while other cells '
     'vary', 'load_cell_stuck: left_rear_right frozen at 9000 counts for 50 samples while other '
     'cells vary'),
    (K.LOAD_CELLS_FROZEN, 'all 8 cells of ADC_LOADCELLS (AD1) unchanged for 50 samples while its '
     'counter advanced', 'load_cells_frozen: all 8 cells of ADC_LOADCELLS (AD1) unchanged for '
     '50 samples while its counter advanced'),
    (K.DAC_FAULT, 'D/A board status 0x01', 'dac_fault: D/A board status 0x01'),
    (K.DAC_ACK_MISMATCH, 'the D/A board reports its last applied command 7 is 10 frames old',
     'dac_ack_mismatch: the D/A board reports its last applied command 7 is 10 frames old'),
    (K.COMMAND_MISSING, 'no command received', 'command_missing: no command received'),
    (K.COMMAND_STALE, 'set 6 cycles ago > timeout 5 cycles',
     'command_stale: set 6 cycles ago > timeout 5 cycles'),
    (K.COMMAND_INVALID, '5 names but 6 efforts', 'command_invalid: 5 names but 6 efforts'),
    (K.SCALE_CALIBRATION_DONE, 'applied: gains from 1 stance(s), largest change 10.00%, '
     'residual 0.5 N', 'scale_calibration_done: applied: gains from 1 stance(s), largest '
     'change 10.00%, residual 0.5 N'),
    (K.SCALE_CALIBRATION_FAILED, 'one stance without its CoP identifies only the total gain',
     'scale_calibration_failed: one stance without its CoP identifies only the total gain'),
    (K.SCALE_STANCE_ABORTED, 'the torque is enabled (disable the outputs first)',
     'scale_stance_aborted: the torque is enabled (disable the outputs first)'),
    (K.COMMANDER_FAULT, '/balance reports FAULT (fall: CoP at the support polygon edge)',
     'commander_fault: /balance reports FAULT (fall: CoP at the support polygon edge)'),
    (K.UPSTREAM, 'board_silent: AD1 never heard in 6 cycles',
     'upstream: board_silent: AD1 never heard in 6 cycles'),
    (K.BAD_INPUT, 'cell_forces_n[3] is not a number: None',
     'bad_input: cell_forces_n[3] is not a number: None'),
    (K.NON_FINITE, 'position_rad[2] = nan', 'non_finite: position_rad[2] = nan'),
    (K.STALE, 'input stamp has not advanced for 5 cycles (stale_cycles 5, last 1.000000 s)',
     'stale: input stamp has not advanced for 5 cycles (stale_cycles 5, last 1.000000 s)'),
    (K.CLOCK, 'now_s went backwards by 1 ms', 'clock: now_s went backwards by 1 ms'),
    (K.FALL, 'left_ankle_pitch angle 0.6 rad beyond the limit 0.5 rad',
     'fall: left_ankle_pitch angle 0.6 rad beyond the limit 0.5 rad'),
    (K.LOW_FORCE, 'CoP invalid for 20 cycles (low_force_cycles 20): total force 3 N',
     'low_force: CoP invalid for 20 cycles (low_force_cycles 20): total force 3 N'),
    (K.INTERNAL, 'ZeroDivisionError: float division by zero',
     'internal: ZeroDivisionError: float division by zero'),
]


def test_golden_covers_every_kind() -> None:
    assert {k for k, _, _ in GOLDEN} == set(FaultKind) - {K.OTHER}


@pytest.mark.parametrize(('kind', 'detail', 'text'), GOLDEN, ids=[k.value for k, _, _ in GOLDEN])
def test_text_round_trip_is_unchanged(kind, detail, text) -> None:
    fault = Fault(kind, detail)
    assert fault == text and str(fault) == text and type(str(fault)) is str
    assert f'{fault}' == text and repr(fault) == repr(text) and hash(fault) == hash(text)
    assert json.dumps([fault]) == json.dumps([text])
    assert (fault.kind, fault.label, fault.detail, fault.latched) == (kind, kind.value, detail,
                                                                      False)
    back = Fault.parse(text)
    assert back == text and back.kind is kind and back.detail == detail and not back.latched
    assert back.source is FaultSource.TEXT
    latch = fault.as_latched()
    assert latch == f'fault_latched: {text}' and latch.latched and latch.kind is kind
    assert latch.detail == detail and latch.list_label == 'fault_latched'
    assert latch.as_latched() is latch
    again = Fault.parse(f'fault_latched: {text}')
    assert again.latched and again.kind is kind and again.detail == detail


def test_a_fault_is_frozen_and_survives_pickle_and_copy() -> None:
    fault = Fault(K.BOARD_SILENT, 'AD1 unheard for 6 cycles', subjects=('AD1',)).as_latched()
    with pytest.raises(AttributeError, match='frozen'):
        fault.kind = K.FALL  # type: ignore[misc]
    with pytest.raises(AttributeError, match='frozen'):
        del fault.detail
    for other in (pickle.loads(pickle.dumps(fault)), copy.copy(fault), copy.deepcopy(fault)):
        assert type(other) is Fault and other == fault
        assert other.fields() == fault.fields()
    assert fault.fields() == {
        'kind': 'board_silent', 'label': 'board_silent', 'detail': 'AD1 unheard for 6 cycles',
        'latched': True, 'source': 'bridge', 'subjects': ['AD1'],
        'text': 'fault_latched: board_silent: AD1 unheard for 6 cycles'}


def test_bad_construction_is_refused() -> None:
    with pytest.raises(TypeError, match='FaultKind'):
        Fault('board_silent', 'x')  # type: ignore[arg-type]
    with pytest.raises(TypeError, match='OTHER'):
        Fault(K.OTHER, 'x')
    with pytest.raises(TypeError, match='FaultSource'):
        Fault(K.FALL, 'x', source='bridge')  # type: ignore[arg-type]
    with pytest.raises(ValueError, match='must be a str'):
        Fault.parse(3)  # type: ignore[arg-type]


@pytest.mark.parametrize(('text', 'label', 'detail', 'latched'), [
    ('dac_timeout: D/A board silent', 'dac_timeout', 'D/A board silent', False),
    ('command_missingness: not a command kind', 'command_missingness', 'not a command kind',
     False),
    ('fault_latched: dac_timeout: x', 'dac_timeout', 'x', True),
    ('no colon at all', 'no colon at all', '', False),
    ('kind:no space', 'kind', 'no space', False),
])
def test_text_of_other_kinds_is_kept_whole(text, label, detail, latched) -> None:
    fault = as_fault(text)
    assert fault == text and fault.kind is K.OTHER
    assert (fault.label, fault.detail, fault.latched) == (label, detail, latched)
    assert as_fault(fault) is fault


def test_filter_by_kind_not_by_text() -> None:
    missing = Fault(K.COMMAND_MISSING, 'no command received')
    stale = Fault(K.COMMAND_STALE, 'set 6 cycles ago > timeout 5 cycles')
    silent = Fault(K.BOARD_SILENT, 'AD1 unheard for 6 cycles')
    # another kind whose detail reads like a command fault is kept
    held = Fault.parse('operator_hold: command_missing: looks like one', FaultSource.HELD)
    latch = missing.as_latched()
    kept = controller_faults((missing, silent, stale, held, latch))
    assert kept == (silent, held, latch)
    assert all(type(f) is Fault for f in kept) and kept[2].latched
    assert {'command_missing', 'command_stale', 'command_invalid'} == COMMAND_FAULT_KINDS
    assert {K.COMMAND_INVALID, K.COMMAND_MISSING, K.COMMAND_STALE} == COMMAND_FAULT_KINDS
    assert {'load_cell_dead', 'load_cell_stuck', 'load_cells_frozen'} == LOAD_CELL_FAULT_KINDS


def test_every_kind_is_documented() -> None:
    bridge = (DOCS / 'hardware-bridge.md').read_text()
    supervisor = (DOCS / 'supervisor.md').read_text()
    sup_kinds = {K.UPSTREAM, K.BAD_INPUT, K.NON_FINITE, K.STALE, K.CLOCK, K.FALL, K.LOW_FORCE,
                 K.INTERNAL}
    for kind in set(FaultKind) - {K.OTHER}:
        doc = supervisor if kind in sup_kinds else bridge
        assert f'`{kind.value}' in doc, kind
