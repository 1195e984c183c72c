"""Bridge + mock hardware back to back over python-can (virtual; opt-in vcan0), faults included.

Each cycle at time t: the mock reads the D/A frames of the previous cycle and sends its
sensor frames, then the bridge decodes them and sends the next command (a joint PD on a
slowly moving target, so the ankles move and frozen-encoder checks have motion to see).

Stated detection latencies (cycles from the first affected frame to the report):
stuck cell <= stuck_cycles (50); dead cell <= dead_cycles (3); dead (frozen) ankle encoder
<= encoder frozen_cycles (100) once the partner ankle moved 50 counts; dropped frame: 1
(frame_missing in that cycle), frames_lost at the next frame; delayed frames: frame_missing
at onset, frames_late when the backlog arrives; silent board <= board_silent_cycles + 1 (6);
one silent message of a board that sends several (classic layout) <= board_silent_cycles + 1;
corrupted frame: counted in the cycle it arrives (wrong_length / counter_reject /
unknown_id). Faults latch once the torque was enabled: each test looks for the fault's
first cycle; `test_fault_latched_until_reset` shows the latch and its reset.
"""

from __future__ import annotations

import dataclasses
import os

import pytest

from hardware_bridge.mock import FaultSpec

#: Opt-in real SocketCAN: BIPED_BALANCE_VCAN=vcan0 (FD layout), =vcan0,vcan1 (classic too).
VCANS = [c for c in os.environ.get('BIPED_BALANCE_VCAN', '').split(',') if c]
DT = 0.001


TRANSPORTS = ['virtual', 'vcan']


@pytest.mark.parametrize('transport', TRANSPORTS)
@pytest.mark.parametrize('layout', ['fd', 'classic'])
def test_healthy_loop_matches_ground_truth(b2b, layout, transport) -> None:
    needed = 1 if layout == 'fd' else 2
    if transport == 'vcan' and len(VCANS) < needed:
        pytest.skip(f'set BIPED_BALANCE_VCAN to {needed} SocketCAN interface(s) '
                    '(e.g. vcan0 or vcan0,vcan1) to run on real vcan')
    rig = b2b(layout, transport=transport)
    for _ in range(300):
        out = rig.step()
    assert out.faults == () and out.torque_enabled
    truth = rig.mock.truth()
    # Zero at start-up: the bridge angle is the true change since t = 0 (quantised).
    for j, name in enumerate(rig.core.joint_names):
        counts_per_rad = abs(rig.mock.encoders.counts_per_rad[j])
        assert out.joint_state.position[j] == pytest.approx(
            truth.joint_angle_rad[name], abs=2.0 / counts_per_rad
        )
    assert abs(truth.joint_angle_rad['left_ankle_pitch']) > 1e-3  # it did move
    # Forces: the untared bridge sees each unit's true offset deviation (std 40 counts).
    total = out.left_wrench.force[2] + out.right_wrench.force[2]
    assert total == pytest.approx(truth.total_force_n, abs=8 * 0.2)
    d = rig.core.diagnostics()
    assert d.decode['decoded'] == sum(d.frames_received.values())
    assert d.dac_ack_lag == 0 and d.bus_errors == 0
    assert rig.mock.stats.commands_applied > 250


def test_tare_refused_while_standing(b2b) -> None:
    rig = b2b('fd')
    for _ in range(3):
        out = rig.step()
    assert out.torque_enabled
    with pytest.raises(RuntimeError, match='tare refused: the torque is enabled'):
        rig.core.start_tare(200)
    rig.core.clear_command()
    rig.core.set_command = lambda *a: None  # the controller stops: outputs disabled
    out = rig.step()
    assert not out.torque_enabled
    total = out.left_wrench.force[2] + out.right_wrench.force[2]
    assert total == pytest.approx(rig.mock.truth().total_force_n, abs=1.6)  # ~40 N
    with pytest.raises(RuntimeError, match=f'total measured force {total:.1f} N > 5.0 N'):
        rig.core.start_tare(200)
    assert not rig.core.tare_active and rig.core.offset_counts == (5000.0,) * 8


def test_tare_mechanics_on_the_standing_mock(b2b) -> None:
    rig = b2b('fd')
    # The mock robot cannot be lifted: lift the force guard to see the tare work.
    lc = dataclasses.replace(rig.config.load_cells, tare_max_force_n=1000.0)
    rig.core.config = dataclasses.replace(rig.config, load_cells=lc)
    rig.core.set_command = lambda *a: None  # outputs disabled during the tare
    out = rig.step()
    before = out.left_wrench.force[2] + out.right_wrench.force[2]
    assert before == pytest.approx(rig.mock.truth().total_force_n, abs=1.6)
    # The tare takes the standing load as zero: the total force then reads ~0 (the
    # ankles may still move, so single cells shift load front <-> rear but the sum stays).
    rig.core.start_tare(200)
    for _ in range(260):
        out = rig.step()
    assert not rig.core.tare_active
    assert 'tare_aborted' not in rig.core.diagnostics().warning_counts
    assert out.left_wrench.force[2] + out.right_wrench.force[2] == pytest.approx(0.0, abs=0.3)
    expected = [o + g * f for o, g, f in zip(
        rig.mock.adc.offsets_counts, rig.mock.adc.gains_counts_per_n,
        rig.mock.truth().cell_force_n.values(), strict=True)]
    assert sum(rig.core.offset_counts) == pytest.approx(sum(expected), abs=300)


def first_fault(rig, kind: str, max_cycles: int) -> int | None:
    return rig.run_until(lambda out: kind in out.fault_kinds(), max_cycles)


def first_warning(rig, kind: str, max_cycles: int) -> int | None:
    return rig.run_until(lambda out: kind in out.warning_kinds(), max_cycles)


START = 0.2  # faults start at 200 ms (cycle 200)
K0 = round(START / DT)


def test_stuck_cell_detected(b2b) -> None:
    rig = b2b(faults=[FaultSpec('stuck_cell', 'left_rear_right', START)])
    k = first_fault(rig, 'load_cell_stuck', 400)
    assert k is not None and K0 < k <= K0 + rig.config.load_cells.stuck_cycles
    assert any('left_rear_right' in f for f in rig.out.faults)
    assert not rig.out.torque_enabled


@pytest.mark.parametrize('level', ['zero', 'full_scale'])
def test_dead_cell_detected(b2b, level) -> None:
    rig = b2b(faults=[FaultSpec('dead_cell', 'right_front_left', START, level=level)])
    k = first_fault(rig, 'load_cell_dead', 400)
    assert k is not None and K0 <= k <= K0 + rig.config.load_cells.dead_cycles
    counts = '0 counts' if level == 'zero' else '65535 counts'
    assert any('right_front_left at ' + counts in f for f in rig.out.faults)


def test_dead_encoder_detected(b2b) -> None:
    rig = b2b(faults=[FaultSpec('dead_encoder', 'left_ankle_pitch', START)])
    k = first_fault(rig, 'encoder_frozen', 600)
    assert k is not None and K0 < k <= K0 + rig.config.encoder_frozen_cycles + 5
    assert any('left_ankle_pitch unchanged' in f for f in rig.out.faults)


def test_dropped_frame_reported(b2b) -> None:
    rig = b2b(faults=[FaultSpec('drop_frame', 'ENC_COUNTS', START, count=1)])
    k = first_warning(rig, 'frame_missing', 400)
    assert k == K0
    k2 = first_warning(rig, 'frames_lost', 5)
    assert k2 == K0 + 1
    assert rig.core.diagnostics().frames_lost['ENC_COUNTS'] == 1
    assert rig.out.torque_enabled  # one lost frame: reported, torque kept



@pytest.mark.parametrize('message', ['ENC_COUNTS_B', 'ADC_LOADCELLS_C'])
def test_one_dropped_message_of_a_board_detected(b2b, message) -> None:
    """Classic layout: one frame of a board stops, its other frames keep coming."""
    rig = b2b('classic', faults=[FaultSpec('drop_frame', message, START)])
    k = first_fault(rig, 'frame_silent', 400)
    assert k is not None and K0 < k <= K0 + rig.config.board_silent_cycles + 1
    assert any(message in f for f in rig.out.faults)
    assert 'board_silent' not in rig.out.fault_kinds()
    assert not rig.out.torque_enabled
    for _ in range(100):  # it stays a fault for as long as the frame is missing
        assert 'frame_silent' in rig.step().fault_kinds()
    if message == 'ENC_COUNTS_B':  # the frozen joints report no old velocity
        assert rig.out.joint_state.velocity[3:] == (0.0, 0.0, 0.0)

def test_delayed_frames_reported(b2b) -> None:
    rig = b2b(faults=[FaultSpec('delay_frame', 'ADC_LOADCELLS', START, START + 0.05,
                                delay_cycles=3)])
    k = first_warning(rig, 'frame_missing', 400)
    assert k == K0
    k2 = first_warning(rig, 'frames_late', 100)
    assert k2 is not None and k2 <= K0 + 50 + 3 + 1
    assert rig.core.diagnostics().late_frames['ADC_LOADCELLS'] >= 1


@pytest.mark.parametrize(('board', 'node'), [('adc', 'ADC_BOARD'), ('counter', 'COUNTER_BOARD'),
                                             ('dac', 'DAC_BOARD')])
def test_silent_board_detected(b2b, board, node) -> None:
    rig = b2b(faults=[FaultSpec('silent_board', board, START)])
    k = first_fault(rig, 'board_silent', 400)
    assert k is not None and k <= K0 + rig.config.board_silent_cycles + 1
    assert any(node in f for f in rig.out.faults)
    assert not rig.out.torque_enabled



def test_fault_latched_until_reset(b2b) -> None:
    """A board silent for 20 ms: torque stays zero after it speaks again, until the reset."""
    rig = b2b(faults=[FaultSpec('silent_board', 'adc', START, START + 0.02)])
    k = first_fault(rig, 'board_silent', 400)
    assert k is not None and k <= K0 + rig.config.board_silent_cycles + 1
    for _ in range(200):  # the board is back after 20 ms
        out = rig.step()
        assert not out.torque_enabled
    assert out.fault_kinds() == {'fault_latched'}
    assert out.faults[0].startswith('fault_latched: board_silent: ADC_BOARD')
    rig.core.reset_faults()
    out = rig.step()
    assert out.torque_enabled and out.faults == ()
    assert rig.core.diagnostics().latched_fault == ''

@pytest.mark.parametrize(
    ('mode', 'counter'),
    [('wrong_dlc', 'wrong_length'), ('unknown_id', 'unknown_id'), ('garbage', None)],
)
def test_corrupt_frame_counted(b2b, mode, counter) -> None:
    rig = b2b(faults=[FaultSpec('corrupt_frame', 'ENC_COUNTS', START, count=1, mode=mode)])
    for _ in range(K0 + 3):
        rig.step()
    d = rig.core.diagnostics()
    if counter is not None:
        assert d.decode[counter] == 1
    else:  # random bytes of the right length: rejected by the counter or the step check
        rejected = d.counter_rejects['ENC_COUNTS'] + d.implausible_frames['ENC_COUNTS']
        assert rejected >= 1 or d.frames_lost['ENC_COUNTS'] >= 1
    truth = rig.mock.truth()
    q = rig.out.joint_state.position[2]
    assert q == pytest.approx(truth.joint_angle_rad['left_ankle_pitch'], abs=1e-3)


def test_dropped_commands_trip_the_dac_watchdog(b2b) -> None:
    rig = b2b(faults=[FaultSpec('drop_frame', 'DAC_COMMAND', START, START + 0.03)])
    k = first_warning(rig, 'dac_watchdog', 400)
    # The D/A board zeroes its outputs on the 10th cycle without a command; its ack
    # reports it, the bridge sees the ack one cycle later.
    assert k is not None and K0 + 9 <= k <= K0 + 12
    assert rig.core.diagnostics().dac_ack_lag > 0


def test_delayed_commands_reported_by_the_ack(b2b) -> None:
    rig = b2b(faults=[FaultSpec('delay_frame', 'DAC_COMMAND', START, delay_cycles=3)])
    k = first_warning(rig, 'dac_ack_lag', 400)
    # The ack of the first cycle after the onset already answers an older command.
    assert k is not None and K0 <= k <= K0 + 2
    for _ in range(20):
        rig.step()
    assert rig.core.diagnostics().dac_ack_lag == 3
    assert rig.out.torque_enabled  # reported, the torque is kept


def test_shutdown_disables_the_mock_outputs(b2b) -> None:
    rig = b2b('fd')
    for _ in range(50):
        rig.step()
    assert rig.mock.truth().outputs_enabled
    rig.core.begin_shutdown()
    while not rig.core.shutdown_complete:
        rig.step()
    rig.step()  # the mock reads the last zero frame
    truth = rig.mock.truth()
    assert not truth.outputs_enabled
    assert all(c == 0 for c in truth.dac_output_codes.values())
