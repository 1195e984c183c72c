"""Bridge core against scripted fake boards on virtual buses: outputs, command checks, faults."""

from __future__ import annotations

import math

import can
import pytest

from hardware_bridge.bridge import BridgeCore, load_bridge_config
from hardware_bridge.calibration import DifferentiatingFilter, EncoderCalibration, EncoderUnwrapper
from hardware_bridge.codec import find_config_file

DT = 0.001
GOOD = [0.0, 0.0, 1.0, -0.5, 10.0, 0.0]  # leg_swing 10 N m saturates at 4 N m


def k_nm_per_code(gear: float, eff: float) -> float:
    return 10.0 / 32768 * 0.3 * 0.0234 * gear * eff


def step(core, boards, k, efforts=GOOD, send=True):
    if send:
        boards.send()
    if efforts is not None:
        core.set_command(k * DT, core.joint_names, efforts)
    return core.cycle(k * DT)


def test_outputs_hand_computed(rig) -> None:
    core, boards = rig
    out = step(core, boards, 0)
    assert out.torque_enabled  # start-up sample: zero of the encoders
    # left_ankle_pitch +560 counts: 2 pi 560 / (2000 * 28) = 0.02 pi rad; left_ankle_roll
    # -1320 counts: -2 pi 1320 / (2000 * 66) = -0.02 pi rad; both in 4 cycles (140 and 330
    # counts per cycle, under the 179 / 421 counts of 20 rad/s).
    for k in range(1, 4):
        boards.encoders[2] += 140
        boards.encoders[0] -= 330
        assert step(core, boards, k).faults == ()
    boards.encoders[2] += 140
    boards.encoders[0] -= 330
    boards.cells[0] = 15000  # left_front_left: (15000 - 5000) * 0.001 = 10 N
    boards.cells[5] = 7000  # right_front_right: 2 N at (0.07, -0.04)
    boards.commands()
    out = step(core, boards, 4)
    assert out.faults == () and out.torque_enabled and out.sensors_valid
    js = out.joint_state
    assert js.stamp_s == pytest.approx(0.004) and js.name == core.joint_names
    assert js.position[2] == pytest.approx(0.02 * math.pi)
    assert js.position[0] == pytest.approx(-0.02 * math.pi)
    assert js.position[1] == 0.0
    lw, rw = out.left_wrench, out.right_wrench
    assert lw.frame_id == 'left_sole' and rw.frame_id == 'right_sole'
    assert lw.force == pytest.approx((0.0, 0.0, 10.0))
    assert lw.torque == pytest.approx((0.4, -0.7, 0.0))
    assert rw.force == pytest.approx((0.0, 0.0, 2.0))
    assert rw.torque == pytest.approx((-0.08, -0.14, 0.0))
    assert out.load_cells.labels[0] == 'left_front_left'
    assert out.load_cells.data == pytest.approx([10.0, 0, 0, 0, 0, 2.0, 0, 0])
    # D/A: pitch 1 N m -> round(1 / k) codes; leg swing 10 N m saturates at 4 N m.
    k_pitch = k_nm_per_code(28, 0.80)
    k_swing = k_nm_per_code(111, 0.72)
    (name, sig), = boards.commands()
    assert name == 'DAC_COMMAND'
    assert sig['DAC_L_ANKLE_PITCH'] == round(1.0 / k_pitch) == 20838
    assert sig['DAC_R_ANKLE_PITCH'] == round(-0.5 / k_pitch)
    assert sig['DAC_LEG_SWING'] == round(4.0 / k_swing)
    assert sig['DAC_L_ANKLE_ROLL'] == 0 and sig['DAC_STATUS'] == 1
    assert sig['DAC_COUNTER'] == 4  # the fifth command frame
    assert js.effort[2] == pytest.approx(20838 * k_pitch)
    assert js.effort[4] == pytest.approx(round(4.0 / k_swing) * k_swing)
    assert abs(js.effort[4] - 4.0) < k_swing


def test_before_the_first_frames_outputs_are_flagged_invalid_and_read_zero(rig) -> None:
    core, boards = rig
    out = step(core, boards, 0, send=False)
    assert not out.sensors_valid and not out.torque_enabled
    assert out.load_cells.data == (0.0,) * 8  # not -offset * newtons_per_count = -5 N
    assert out.left_wrench.force == (0.0, 0.0, 0.0)


def test_positions_and_velocity_match_the_calibration_classes(rig) -> None:
    core, boards = rig
    cal = EncoderCalibration(2000, 28)
    ref = EncoderUnwrapper(cal)
    filt = DifferentiatingFilter(50.0)
    raw = 65000
    for k in range(60):
        raw = (raw + 37 * (k % 7) - 90) % 65536  # moves both ways, wraps at 65536
        boards.encoders[3] = raw
        out = step(core, boards, k)
        angle = ref.update(raw)
        v = filt.update(angle, DT if k else 0.0)
        assert out.joint_state.position[3] == pytest.approx(angle, abs=1e-12)
        assert out.joint_state.velocity[3] == pytest.approx(v, rel=1e-9, abs=1e-12)
    assert ref.unwrapped_counts != 0


def test_command_timeout_zero_torque_and_fault(rig) -> None:
    core, boards = rig
    for k in range(3):
        step(core, boards, k)
    boards.commands()
    core.set_command(3 * DT, core.joint_names, GOOD)
    # 5 ms timeout: at +5 ms still fine, at +6 ms stale.
    for k in range(4, 9):
        boards.send()
        out = core.cycle(k * DT)
        assert out.torque_enabled, out.faults
    boards.send()
    out = core.cycle(9 * DT)
    assert not out.torque_enabled
    assert out.fault_kinds() == {'command_stale'}
    assert out.faults[0] == 'command_stale: set 6 cycles ago > timeout 5 cycles'
    assert out.joint_state.effort == (0.0,) * 6
    _name, sig = boards.commands()[-1]
    assert sig['DAC_STATUS'] == 0 and all(sig[s] == 0 for s in core.config.dac_signals)
    # Latched: a fresh command does not bring the torque back by itself ...
    out = step(core, boards, 10)
    assert not out.torque_enabled
    assert out.fault_kinds() == {'fault_latched'}
    assert out.faults[0].startswith('fault_latched: command_stale: set 6 cycles ago')
    assert core.latched_fault.startswith('command_stale')
    assert core.diagnostics().latched_fault == core.latched_fault
    # ... the explicit reset does, in the next cycle (the cause is gone).
    core.reset_faults()
    out = step(core, boards, 11)
    assert out.torque_enabled and out.faults == ()
    assert 'fault_reset' in out.warning_kinds() and core.latched_fault == ''


def test_missing_command_zero_torque(rig) -> None:
    core, boards = rig
    for k in range(3):
        out = step(core, boards, k, efforts=None)
    assert out.fault_kinds() == {'command_missing'} and not out.torque_enabled
    assert all(sig['DAC_STATUS'] == 0 for _, sig in boards.commands())
    # Before the torque was ever enabled (start-up) nothing is latched.
    out = step(core, boards, 3)
    assert out.torque_enabled and core.latched_fault == ''
    # Once enabled, a missing command latches; reset refused while it is still missing.
    core.clear_command()
    out = step(core, boards, 4, efforts=None)
    assert not out.torque_enabled and core.latched_fault.startswith('command_missing')
    core.reset_faults()
    out = step(core, boards, 5, efforts=None)
    assert 'fault_reset_refused: still active: command_missing' in out.warnings[-1]
    out = step(core, boards, 6)
    assert out.fault_kinds() == {'fault_latched'}  # a refused reset is not remembered


@pytest.mark.parametrize(
    ('names', 'efforts', 'text'),
    [
        (['left_ankle_roll'] * 6, [0.0] * 6, 'not the configured set'),
        (['a', 'b', 'c', 'd', 'e', 'f'], [0.0] * 6, "unknown ['a'"),
        (None, [0.0] * 5, '6 names but 5 efforts'),
        (None, [0.0, math.nan, 0, 0, 0, 0], 'effort of right_ankle_roll is nan'),
        (None, [0.0, 0, 0, math.inf, 0, 0], 'is inf'),
        (None, ['x'] * 6, "effort of left_ankle_roll is 'x', not a finite real number"),
        # repr() of an int beyond Python's 4300-digit limit raises: the message must not
        (None, [10**5000] + [0.0] * 5, 'effort of left_ankle_roll is <int that cannot be shown>'),
        ([10**5000, 'b', 'c', 'd', 'e', 'f'], [0.0] * 6, 'unknown <names that cannot be shown>'),
    ],
)
def test_bad_command_zero_torque_and_fault(rig, names, efforts, text) -> None:
    core, boards = rig
    for k in range(2):
        step(core, boards, k)
    assert step(core, boards, 2).torque_enabled
    boards.send()
    core.set_command(3 * DT, core.joint_names if names is None else names, efforts)
    out = core.cycle(3 * DT)
    assert not out.torque_enabled
    assert out.fault_kinds() == {'command_invalid'}
    assert text in out.faults[0]
    assert boards.commands()[-1][1]['DAC_STATUS'] == 0
    assert core.diagnostics().command_rejects == 1


def test_foreign_command_frame_is_a_fault_and_counted(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    assert step(core, boards, 1).torque_enabled
    foreign = {s: 30000 for s in core.config.dac_signals}
    foreign.update({'DAC_COUNTER': 0, 'DAC_STATUS': 1})
    boards.send_raw('can0', boards.codec.encode('DAC_COMMAND', foreign))
    out = step(core, boards, 2)
    assert not out.torque_enabled
    assert out.faults == ('foreign_command: DAC_COMMAND x1 received from another sender (the '
                          'bridge alone sends this id)',)
    assert core.diagnostics().ignored_frames == {'DAC_COMMAND': 1}


def test_command_in_any_joint_order(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    names = list(reversed(core.joint_names))
    boards.send()
    core.set_command(DT, names, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # 1 N m on left_ankle_pitch
    out = core.cycle(DT)
    assert out.torque_enabled
    assert out.joint_state.effort[2] == pytest.approx(1.0, abs=1e-4)


def test_command_stamp_that_cannot_be_shown_is_invalid_not_raised(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    boards.send()
    core.set_command(10**5000, core.joint_names, [0.0] * 6)
    out = core.cycle(DT)
    assert out.faults[0] == ('command_invalid: stamp <int that cannot be shown> is not a finite '
                             'real number')


@pytest.mark.parametrize('form', ['tuple', 'list', 'generator', 'ints', 'list_names'])
def test_command_fast_path_and_full_check_agree(rig, form) -> None:
    """Every accepted command form (the supervisor's tuple fast path too) sends the same codes."""
    core, boards = rig
    step(core, boards, 0)
    efforts = [0.0, -0.25, 1.0, -0.5, 3.0, 0.125]
    names = tuple(core.joint_names)
    given = {'tuple': tuple(efforts), 'list': list(efforts), 'generator': iter(efforts),
             'ints': [round(e) for e in efforts], 'list_names': tuple(efforts)}[form]
    if form == 'ints':
        efforts = [float(round(e)) for e in efforts]
    boards.send()
    boards.commands()
    core.set_command(DT, list(names) if form == 'list_names' else names, given)
    out = core.cycle(DT)
    assert out.torque_enabled
    assert out.faults == ()
    sent = boards.commands()[-1][1]
    reference = BridgeCore(core.config)  # the arithmetic of a fresh core, full check path
    reference.set_command(DT, list(reversed(names)), list(reversed(efforts)))
    stored = reference._commands.command.efforts_nm  # the full check's, in joint order
    codes = [round(max(-d.torque_limit_nm, min(d.torque_limit_nm, e)) / d.torque_per_code_nm)
             for e, d in zip(stored, core.config.dacs, strict=True)]
    assert [sent[s] for s in core.config.dac_signals] == codes


def test_ack_enable_bit_alone_reports_nothing_and_its_fault_bit_faults(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    assert step(core, boards, 1).warnings == ()  # DAC_ACK status 0x02: outputs enabled
    boards.status['DAC_ACK'] = 0x02 | 0x01
    out = step(core, boards, 2)
    assert 'dac_fault: D/A board status 0x03' in out.faults


def test_shutdown_sends_zero_frames_for_configured_cycles(rig) -> None:
    core, boards = rig
    for k in range(3):
        step(core, boards, k)
    boards.commands()
    core.begin_shutdown()
    n = core.config.shutdown_zero_cycles
    for k in range(3, 3 + n):
        assert not core.shutdown_complete
        out = step(core, boards, k)  # a valid command keeps arriving: still zero
        assert not out.torque_enabled
    assert core.shutdown_complete
    frames = boards.commands()
    assert len(frames) == n
    for _, sig in frames:
        assert sig['DAC_STATUS'] == 0
        assert all(sig[s] == 0 for s in core.config.dac_signals)
    # An orderly shutdown leaves no latched fault behind, even once the command went stale.
    core.clear_command()
    for k in range(3 + n, 10 + n):
        step(core, boards, k, efforts=None)
    assert core.latched_fault == ''


def test_silent_board_detected_within_stated_cycles(rig) -> None:
    core, boards = rig
    for k in range(3):
        assert step(core, boards, k).torque_enabled or k == 0
    boards.skip = {'ENC_COUNTS'}
    silent = core.config.board_silent_cycles  # 5: fault on the 6th cycle without a frame
    for k in range(3, 3 + silent):
        out = step(core, boards, k)
        assert out.torque_enabled, (k, out.faults)
        assert 'frame_missing: ENC_COUNTS' in out.warnings
    out = step(core, boards, 3 + silent)
    assert 'board_silent' in out.fault_kinds()
    assert 'COUNTER_BOARD unheard for 6 cycles' in ' '.join(out.faults)
    assert not out.torque_enabled
    boards.skip = set()
    out = step(core, boards, 4 + silent)
    assert 'board_silent' not in out.fault_kinds()


def test_board_fault_status_zero_torque(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    boards.status['ADC_LOADCELLS'] = 0x01
    out = step(core, boards, 1)
    assert out.fault_kinds() == {'board_fault'} and not out.torque_enabled
    core.reset_faults()  # refused: the board still reports its fault
    out = step(core, boards, 2)
    assert out.fault_kinds() == {'board_fault', 'fault_latched'}
    assert 'fault_reset_refused' in out.warning_kinds()
    boards.status['ADC_LOADCELLS'] = 0x02  # overrange only: a warning, not latched
    out = step(core, boards, 3)
    assert out.fault_kinds() == {'fault_latched'} and not out.torque_enabled
    core.reset_faults()
    out = step(core, boards, 4)
    assert out.torque_enabled and 'board_overrange' in out.warning_kinds()
    out = step(core, boards, 5)
    assert out.torque_enabled  # warnings never latch


def test_bad_frames_counted_dropped_never_half_applied(rig) -> None:
    core, boards = rig
    for k in range(2):
        step(core, boards, k)
    before = step(core, boards, 2).load_cells.data
    boards.cells = [30000] * 8
    good = boards.frame('ADC_LOADCELLS', counter=boards.counters['ADC_LOADCELLS'])
    short = can.Message(arbitration_id=good.arbitration_id, is_extended_id=False, is_fd=True,
                        data=bytes(good.data)[:12])
    boards.send_raw('can0', short)
    boards.send_raw('can0', can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b'x'))
    boards.send_raw('can0', can.Message(arbitration_id=0x100, is_extended_id=False,
                                        is_fd=False, data=bytes(8)))
    boards.send_raw('can0', can.Message(is_error_frame=True))
    boards.send(['ENC_COUNTS', 'DAC_ACK'])
    core.set_command(3 * DT, core.joint_names, GOOD)
    out = core.cycle(3 * DT)
    assert out.load_cells.data == before  # nothing of the bad ADC frame applied
    d = core.diagnostics()
    assert d.decode['wrong_length'] == 1 and d.decode['unknown_id'] == 1
    assert d.decode['wrong_format'] == 1 and d.decode['error_frame'] == 1
    assert d.last_decode_error


def test_counter_gap_repeat_and_late_frames(rig) -> None:
    core, boards = rig
    for k in range(3):
        step(core, boards, k)
    boards.counters['ENC_COUNTS'] += 2  # two frames lost
    out = step(core, boards, 3)
    assert 'frames_lost: ENC_COUNTS 2 before counter 5' in out.warnings
    assert core.diagnostics().frames_lost['ENC_COUNTS'] == 2
    boards.counters['ADC_LOADCELLS'] -= 1  # a repeated counter: rejected, not applied
    boards.cells[0] = 20000
    out = step(core, boards, 4)
    assert 'counter_reject' in out.warning_kinds()
    assert out.load_cells.data[0] == pytest.approx(0.0)
    out = step(core, boards, 5)  # the next one follows the resynchronised counter
    assert out.load_cells.data[0] == pytest.approx(15.0)
    boards.send(['ENC_COUNTS'])  # two ENC frames in one cycle: late
    out = step(core, boards, 6)
    assert 'frames_late: ENC_COUNTS x2 in one cycle' in out.warnings
    # A stale (older) frame arriving out of order is dropped without losing the sequence.
    lost = core.diagnostics().frames_lost['ADC_LOADCELLS']
    boards.cells[0] = 40000
    old = boards.frame('ADC_LOADCELLS', counter=boards.counters['ADC_LOADCELLS'] - 4)
    boards.send_raw('can0', old)
    boards.cells[0] = 21000
    out = step(core, boards, 7)
    assert 'counter_reject' in out.warning_kinds()
    assert out.load_cells.data[0] == pytest.approx(16.0)  # the current frame, not the stale
    assert core.diagnostics().frames_lost['ADC_LOADCELLS'] == lost


def test_encoder_jump_frame_dropped_and_fault(rig) -> None:
    core, boards = rig
    for k in range(2):
        step(core, boards, k)
    boards.encoders[4] += 20000  # a counter board reset: far beyond 707 counts per cycle
    out = step(core, boards, 2)
    assert out.fault_kinds() == {'encoder_jump'} and not out.torque_enabled
    assert out.joint_state.position[4] == 0.0
    assert core.diagnostics().implausible_frames['ENC_COUNTS'] == 1
    # Persistent: every later frame follows the offset smoothly. From the 3rd such frame
    # on the joint is off track, and stays so although 20000 counts are within reach of
    # 707 counts/cycle after 29 cycles: only a jump back (or a rezero) ends it.
    for k in range(3, 40):
        boards.encoders[4] += 5
        out = step(core, boards, k)
        assert 'encoder_jump' in out.fault_kinds(), k
        assert out.joint_state.position[4] == 0.0
    assert 'frames off track: counter board reset? rezero_encoders()' in ' '.join(out.faults)
    core.rezero_encoders()  # the explicit way out (the outputs are disabled): new zero
    core.reset_faults()  # and the latched fault cleared
    out = step(core, boards, 40)
    assert out.torque_enabled and out.joint_state.position == (0.0,) * 6
    boards.encoders[4] += 555
    out = step(core, boards, 41)
    assert out.joint_state.position[4] == pytest.approx(2 * math.pi * 555 / (2000 * 111))


def test_dead_and_stuck_cells(rig) -> None:
    core, boards = rig
    lc = core.config.load_cells
    for k in range(lc.stuck_cycles + 5):
        boards.cells = [5000 + (k % 5)] * 8
        boards.cells[6] = 0  # right_rear_left dead at 0 counts from the start
        boards.cells[1] = 6000  # left_front_right frozen
        out = step(core, boards, k)
        dead = [f for f in out.faults if f.startswith('load_cell_dead')]
        if k + 1 >= lc.dead_cycles:
            assert dead == ['load_cell_dead: right_rear_left at 0 counts for '
                            f'{k + 1} samples (rail zones <= 655, >= 64880)'], k
        else:
            assert not dead
        stuck = sorted(f.split()[1] for f in out.faults if f.startswith('load_cell_stuck'))
        if k >= lc.stuck_cycles:  # k samples unchanged after the first one
            assert stuck == ['left_front_right', 'right_rear_left'], k
        else:
            assert not stuck, k
    assert not out.torque_enabled


def test_frozen_encoder_while_partner_moves(rig) -> None:
    core, boards = rig
    cfg = core.config
    n = cfg.encoder_frozen_cycles
    first = None
    for k in range(n + 20):
        boards.encoders[3] += 3  # right ankle pitch moves; left (index 2) frozen
        out = step(core, boards, k)
        if 'encoder_frozen' in out.fault_kinds() and first is None:
            first = k
    # Motion of 3 counts/cycle reaches 50 counts after 17 samples; the fault comes with the
    # n-th unchanged sample (the start-up sample counts as the first): cycle n - 1.
    assert first == n - 1
    assert any('left_ankle_pitch unchanged' in f for f in out.faults)


def test_tare_replaces_offsets(rig) -> None:
    core, boards = rig
    step(core, boards, 0, efforts=None)  # outputs disabled, feet unloaded
    core.start_tare(4)
    assert core.tare_active
    for k, extra in enumerate([100, 102, 98, 100], start=1):
        boards.cells = [5000 + extra + i for i in range(8)]
        out = step(core, boards, k, efforts=None)
    assert not core.tare_active and 'tare_done' in out.warning_kinds()
    assert core.offset_counts == pytest.approx([5100 + i for i in range(8)])
    assert core.diagnostics().offset_counts == core.offset_counts
    boards.cells = [5100 + i + 1000 for i in range(8)]
    out = step(core, boards, 6)
    assert out.load_cells.data == pytest.approx([1.0] * 8)


def test_tare_refused_with_torque_enabled_a_cell_fault_or_a_load(rig) -> None:
    core, boards = rig
    with pytest.raises(RuntimeError, match='tare refused: no sample of every load cell yet'):
        core.start_tare(4)
    step(core, boards, 0)
    out = step(core, boards, 1)
    assert out.torque_enabled
    with pytest.raises(RuntimeError, match='tare refused: the torque is enabled'):
        core.start_tare(4)
    assert not core.tare_active
    # Outputs disabled, but the robot stands: 8 x 1000 counts = 8 N > 5 N.
    core.clear_command()
    boards.cells = [6000] * 8
    step(core, boards, 2, efforts=None)
    with pytest.raises(RuntimeError, match=r'total measured force 8.0 N > 5.0 N'):
        core.start_tare(4)
    # A dead cell.
    boards.cells = [5000] * 8
    boards.cells[3] = 0
    for k in range(3, 3 + core.config.load_cells.dead_cycles):
        out = step(core, boards, k, efforts=None)
    assert 'load_cell_dead' in out.fault_kinds()
    with pytest.raises(RuntimeError, match=r'a load-cell fault is active \(load_cell_dead'):
        core.start_tare(4)
    # Healthy and unloaded (4 N < 5 N): accepted; enabling the torque aborts it.
    boards.cells = [5500] * 8
    k = 10
    out = step(core, boards, k, efforts=None)
    core.start_tare(50)
    core.reset_faults()
    out = step(core, boards, k + 1)  # a command: the torque comes on (after this cycle)
    assert out.torque_enabled
    assert core.tare_active
    out = step(core, boards, k + 2)
    assert not core.tare_active
    assert 'tare_aborted: the torque is enabled (disable the outputs first)' in out.warnings
    assert core.offset_counts == (5000.0,) * 8

def test_tare_of_new_cells_far_from_their_configured_zero(rig) -> None:
    # New cells whose real zero is 1000 counts above the configured 5000: unloaded, they
    # read 8 N > tare_max_force_n, so a plain tare is refused; the operator confirms the
    # feet carry nothing and the tare learns the real offsets.
    core, boards = rig
    boards.cells = [6000] * 8
    step(core, boards, 0, efforts=None)
    with pytest.raises(RuntimeError, match=r'unloaded_confirmed=True'):
        core.start_tare(4)
    core.start_tare(4, unloaded_confirmed=True)
    for k in range(1, 6):
        step(core, boards, k, efforts=None)
    assert not core.tare_active and core.offset_counts == (6000.0,) * 8
    assert step(core, boards, 7, efforts=None).load_cells.data == (0.0,) * 8
    # The torque check still applies with the confirmation.
    step(core, boards, 8)
    assert step(core, boards, 9).torque_enabled
    with pytest.raises(RuntimeError, match='the torque is enabled'):
        core.start_tare(4, unloaded_confirmed=True)


def test_classic_layout_two_buses(classic_config, make_rig) -> None:
    core, boards = make_rig(classic_config)
    boards.encoders[5] += 2220  # lateral sway: 2 pi 2220 / (2000 * 111) = 0.02 pi
    for k in range(3):
        out = step(core, boards, k)
    assert out.faults == () and out.torque_enabled
    assert out.joint_state.position[5] == 0.0  # zero at start-up
    for k in range(3, 7):
        boards.encoders[5] += 555  # 2220 in 4 cycles (707 counts per cycle at most)
        out = step(core, boards, k)
    assert out.joint_state.position[5] == pytest.approx(0.02 * math.pi)
    frames = boards.commands()
    names = sorted({n for n, _ in frames})
    assert names == ['DAC_COMMAND_A', 'DAC_COMMAND_B']
    last = {n: s for n, s in frames}
    assert last['DAC_COMMAND_A']['DAC_L_ANKLE_PITCH'] == 20838
    assert last['DAC_COMMAND_B']['DAC_LEG_SWING'] == round(4.0 / k_nm_per_code(111, 0.72))
    assert core.diagnostics().buses_up == {'can0': True, 'can1': True}



def test_one_stale_frame_of_a_multi_frame_board_is_a_fault(classic_config, make_rig) -> None:
    core, boards = make_rig(classic_config)
    for k in range(5):
        boards.encoders[3] += 30 * k  # right ankle pitch (ENC_COUNTS_B) accelerates
        out = step(core, boards, k)
    assert out.torque_enabled and out.joint_state.velocity[3] > 0.0
    held = out.joint_state.position[3]
    held_velocity = out.joint_state.velocity[3:]
    boards.skip = {'ENC_COUNTS_B'}  # the counter board keeps sending ENC_COUNTS_A
    silent = classic_config.board_silent_cycles
    for k in range(5, 5 + silent):
        out = step(core, boards, k)
        assert out.torque_enabled, (k, out.faults)
        # A frame merely missing (jitter, a warning): the joints hold their angle and
        # their last filtered velocity, so the damping term sees no one-cycle step to 0.
        assert out.joint_state.position[3] == held
        assert out.joint_state.velocity[3:] == held_velocity
    out = step(core, boards, 5 + silent)
    assert not out.torque_enabled
    assert f'frame_silent: ENC_COUNTS_B unheard for {silent + 1} cycles' in out.faults
    # Silent beyond the bound (a fault): the frozen velocity is no longer published.
    assert out.joint_state.velocity[3:] == (0.0, 0.0, 0.0)
    assert 'board_silent' not in out.fault_kinds()  # the board itself is heard
    boards.skip = set()
    out = step(core, boards, 6 + silent)
    assert out.fault_kinds() == {'fault_latched'}  # the cause is gone, the latch stays


def test_rx_backlog_over_the_bound_is_a_fault(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    bound = core.config.max_frames_per_cycle
    for _ in range(bound // 3 + 2):  # 3 sensor frames per send: more than the bound
        boards.send()
    out = step(core, boards, 1, send=False)
    assert f'rx_backlog: can0 has more than {bound} frames waiting' in out.faults
    assert not out.torque_enabled

def test_encoder_counter_width_from_the_dbc(tmp_path, make_rig) -> None:
    """A 12-bit counter (DBC) wraps at 4096: the bridge unwraps it at 12 bits, not 16."""
    dbc = find_config_file('biped_io_fd.dbc').read_text()
    old = 'SG_ ENC_L_ANKLE_ROLL : 0|16@1+'
    assert old in dbc
    (tmp_path / 'biped_io_fd.dbc').write_text(dbc.replace(old, 'SG_ ENC_L_ANKLE_ROLL : 0|12@1+'))
    yaml = find_config_file('hardware_bridge.yaml').read_text()
    (tmp_path / 'hb.yaml').write_text(yaml.replace('max_step_counts: 4000',
                                                   'max_step_counts: 1000'))
    config = load_bridge_config(tmp_path / 'hb.yaml')
    assert config.encoders[0].counter_bits == 12 and config.encoders[1].counter_bits == 16
    core, boards = make_rig(config)
    boards.encoders[0] = 4090
    step(core, boards, 0)
    boards.encoders[0] = 5  # +11 counts through the 12-bit wrap
    out = step(core, boards, 1)
    assert 'encoder_jump' not in out.fault_kinds(), out.faults
    assert out.joint_state.position[0] == pytest.approx(2 * math.pi * 11 / (2000 * 66))

class DyingBus(can.BusABC):
    """Wraps a virtual bus; `die()` makes every send and receive raise CanOperationError."""

    def __init__(self, inner: can.BusABC) -> None:
        super().__init__(channel=inner.channel_info)
        self.inner = inner
        self.dead = False

    def send(self, msg, timeout=None):
        if self.dead:
            raise can.CanOperationError('bus-off (simulated)')
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        if self.dead:
            raise can.CanOperationError('bus-off (simulated)')
        return self.inner.recv(timeout), False

    def shutdown(self):
        super().shutdown()
        self.inner.shutdown()


def test_bus_dies_reported_and_reopened_with_backoff(fd_config, make_rig) -> None:
    state = {'refuse': 0, 'opened': []}

    def wrap(inner, bus_config):
        if state['refuse'] > 0:
            state['refuse'] -= 1
            inner.shutdown()
            raise can.CanInitializationError('no such device (simulated)')
        b = DyingBus(inner)
        state['opened'].append(b)
        return b

    core, boards = make_rig(fd_config, wrap)
    for k in range(3):
        assert step(core, boards, k).torque_enabled or k == 0
    state['opened'][-1].dead = True
    state['refuse'] = 2  # the first two reopen attempts fail too
    out = step(core, boards, 3)
    assert 'bus_error' in out.fault_kinds() and not out.torque_enabled
    assert out.joint_state.stamp_s == pytest.approx(0.003)  # outputs still produced
    d = core.diagnostics()
    # the receive, then this cycle's zero frame tried on it before it is closed
    assert d.bus_errors == 2 and d.buses_up == {'can0': False}
    assert 'bus-off (simulated)' in d.last_error
    # Back-off 10 ms, then 20 ms, then 40 ms: attempts at t = 13 ms (refused),
    # 33 ms (refused), 73 ms (succeeds).
    attempts = []
    for k in range(4, 80):
        before = core.diagnostics().bus_errors
        out = step(core, boards, k)
        if core.diagnostics().bus_errors != before or core.diagnostics().buses_up['can0']:
            attempts.append(k)
            if core.diagnostics().buses_up['can0']:
                break
        else:
            assert 'bus_down' in out.fault_kinds()
    assert attempts == [13, 33, 73]
    assert core.diagnostics().bus_reopens == 1
    assert 'no such device' in core.diagnostics().last_error
    # Sensors flow again on the new bus; torque comes back after the reset.
    for k in range(74, 77):
        out = step(core, boards, k)
    assert out.fault_kinds() == {'fault_latched'}
    assert core.latched_fault.startswith('bus_error: can0')  # the first reason
    core.reset_faults()
    out = step(core, boards, 77)
    assert out.torque_enabled, out.faults
    assert len(state['opened']) == 2


class FailingSendBus(can.BusABC):
    """Every send raises (bus-off); nothing is ever received."""

    def __init__(self) -> None:
        super().__init__(channel='failing')

    def send(self, msg, timeout=None):
        raise can.CanOperationError('bus-off (simulated)')

    def _recv_internal(self, timeout):
        return None, False


def test_shutdown_counts_delivered_frames_and_reports_failure(fd_config) -> None:
    core = BridgeCore(fd_config, lambda bus: FailingSendBus())
    core.begin_shutdown()
    n = 0
    while not core.shutdown_complete:
        core.cycle(n * DT)
        n += 1
    d = core.diagnostics()
    assert d.frames_sent == 0 and d.shutdown_frames_sent == 0
    assert n == fd_config.shutdown_max_cycles  # not shutdown_zero_cycles: nothing delivered
    assert d.shutdown_error.startswith(
        'shutdown gave up after 200 cycles: 10 of 10 zero-torque cycles not delivered '
        '(0 frames sent, 10 needed)')
    assert 'bus-off (simulated)' in d.shutdown_error
    core.close()


def test_shutdown_waits_for_a_reopened_bus(fd_config, make_rig) -> None:
    buses = []

    def wrap(inner, bus_config):
        b = DyingBus(inner)
        buses.append(b)
        return b

    core, boards = make_rig(fd_config, wrap)
    step(core, boards, 0)
    buses[-1].dead = True
    core.begin_shutdown()
    k = 1
    while not core.shutdown_complete:
        step(core, boards, k)
        k += 1
    d = core.diagnostics()
    # The bus died at the first shutdown cycle and reopened 10 ms later: the ten zero
    # rounds are all delivered on the new bus.
    assert d.shutdown_error == '' and d.shutdown_frames_sent == fd_config.shutdown_zero_cycles
    assert k > 1 + fd_config.shutdown_zero_cycles
    frames = boards.commands()
    assert len(frames) >= fd_config.shutdown_zero_cycles
    assert all(sig['DAC_STATUS'] == 0 for _, sig in frames[-10:])


def test_cycle_after_close_raises(rig) -> None:
    core, boards = rig
    step(core, boards, 0)
    core.close()
    boards.commands()
    with pytest.raises(RuntimeError, match=r'closed: open\(\) / cycle\(\) after close\(\)'):
        core.cycle(1.0)
    with pytest.raises(RuntimeError, match='closed'):
        core.open()
    assert boards.commands() == []  # the buses were not reopened, nothing sent
    assert core.diagnostics().buses_up == {'can0': False}
    core.close()  # closing twice is harmless

def test_close_without_shutdown_sends_a_zero_frame(rig) -> None:
    core, boards = rig
    for k in range(3):
        step(core, boards, k)
    boards.commands()
    core.close()
    (_name, sig), = boards.commands()
    assert sig['DAC_STATUS'] == 0 and sig['DAC_LEG_SWING'] == 0
    assert core.diagnostics().buses_up == {'can0': False}


def test_non_finite_cycle_time_refused(fd_config) -> None:
    core = BridgeCore(fd_config)  # no bus opened before the first cycle
    with pytest.raises(ValueError, match='cycle time nan is not finite'):
        core.cycle(math.nan)


def test_command_names_whose_comparison_raises_are_an_invalid_command(rig) -> None:
    """The fast path's ``names == configured`` may raise (an array, a foreign __eq__): never out."""
    core, boards = rig
    step(core, boards, 0)
    assert step(core, boards, 1).torque_enabled

    class Raising:
        def __eq__(self, other: object) -> bool:
            raise RuntimeError('compared')

        __hash__ = object.__hash__

    n = len(core.joint_names)
    for k, names in enumerate((tuple(Raising() for _ in range(n)),
                               tuple([1, 2] for _ in range(n))), start=2):
        boards.send()
        core.set_command(k * DT, names, [0.0] * n)
        out = core.cycle(k * DT)
        assert not out.torque_enabled
        assert 'command_invalid' in out.fault_kinds()


def test_sent_codes_are_the_dac_calibrations(rig) -> None:
    """The D/A stage is calibration/dac.py's convert: the codes sent are exactly its codes."""
    core, boards = rig
    step(core, boards, 0)
    efforts = [0.3, -1.7, 9.0, -0.004, -9.0, 1.25]  # some beyond the torque limits
    boards.send()
    boards.commands()
    core.set_command(DT, core.joint_names, efforts)
    out = core.cycle(DT)
    assert out.torque_enabled
    sent = boards.commands()[-1][1]
    converted = [d.convert(e) for d, e in zip(core.config.dacs, efforts, strict=True)]
    assert [sent[s] for s in core.config.dac_signals] == [c.code for c in converted]
    assert out.joint_state.effort == tuple(c.applied_torque_nm for c in converted)
