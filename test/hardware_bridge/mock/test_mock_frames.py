"""The mock's frames: counts for a known state, counters, the D/A board, delay, watchdog, buses."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import can
import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.mock import FaultSpec, MockConfig, MockHardware, default_layout
from hardware_bridge.mock.frames import CELL_SIGNALS, ENCODER_SIGNALS, cell_signal, joint_token

DT = 0.001


def decode_all(mock: MockHardware, frames) -> dict[str, dict[str, int]]:
    out = {}
    for _, msg in frames:
        d = mock.codec.decode(msg)
        assert d is not None, mock.codec.counters.last_error
        out[d.name] = d.signals
    return out


def test_signal_names_follow_the_dbc():
    assert cell_signal('left_front_left') == 'LC_L_FL'
    assert cell_signal('right_rear_right') == 'LC_R_RR'
    assert joint_token('left_ankle_pitch') == 'L_ANKLE_PITCH'
    assert joint_token('lateral_sway') == 'LATERAL_SWAY'
    assert len(CELL_SIGNALS) == 8 and len(ENCODER_SIGNALS) == 6


def test_flat_standing_counts_match_the_hand_computation(quiet_config):
    mock = MockHardware(quiet_config)
    frames = mock.step(DT)
    assert [mock.codec.spec_by_id(m.arbitration_id).name for _, m in frames] == [
        'ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_ACK']
    sig = decode_all(mock, frames)
    # 4.12 kg on 8 cells: 4.12 * 9.81 / 8 = 5.05215 N -> 5000 + 5052.15 counts
    for cell in CELL_NAMES:
        assert sig['ADC_LOADCELLS'][cell_signal(cell)] == 10052
    assert sig['ADC_LOADCELLS']['ADC_STATUS'] == 0
    for joint in JOINT_NAMES:
        assert sig['ENC_COUNTS'][f'ENC_{joint_token(joint)}'] == 1000
    # the reference decoder (cantools) agrees with the bridge codec on the same bytes
    adc = next(m for _, m in frames if m.arbitration_id == 0x100)
    ref = mock.codec.reference_decode('ADC_LOADCELLS', bytes(adc.data))
    assert ref == sig['ADC_LOADCELLS']


def test_encoder_counts_follow_the_true_angle_and_wrap():
    config = MockConfig(robot=replace(MockConfig().robot, initial_sagittal_theta_rad=0.05),
                        motors=replace(MockConfig().motors, encoder_start_counts=65500))
    mock = MockHardware(config)
    # free fall forward from 0.05 rad: the pitch encoders count up through the 16-bit wrap
    seen = []
    for k in range(1, 200):
        sig = decode_all(mock, mock.step(k * DT))
        seen.append(sig['ENC_COUNTS']['ENC_L_ANKLE_PITCH'])
        q = mock.truth().joint_angle_rad['left_ankle_pitch']
        unwrapped = (seen[-1] - 65500 + 32768) % 65536 - 32768
        counts_per_rad = 28 * 2000 / (2 * math.pi)
        assert abs(unwrapped - (q - 0.05) * counts_per_rad) <= 1.0
    assert max(seen) > 65500 and min(seen) < 1000, 'the counter wrapped'
    # the roll and hip encoders did not move
    assert sig['ENC_COUNTS']['ENC_L_ANKLE_ROLL'] == 65500
    assert sig['ENC_COUNTS']['ENC_LEG_SWING'] == 65500


def test_rolling_counters_wrap_at_256(quiet_config):
    mock = MockHardware(quiet_config)
    counters = []
    for k in range(1, 300):
        sig = decode_all(mock, mock.step(k * DT))
        counters.append((sig['ADC_LOADCELLS']['ADC_COUNTER'], sig['ENC_COUNTS']['ENC_COUNTER'],
                         sig['DAC_ACK']['DACACK_COUNTER']))
    assert counters[0] == (0, 0, 0)
    assert counters[255] == (255, 255, 255)
    assert counters[256] == (0, 0, 0)
    assert all(b[0] == (a[0] + 1) % 256 for a, b in itertools.pairwise(counters))


def test_classic_layout_sends_on_two_buses(make_command):
    config = MockConfig(layout=default_layout('classic'))
    mock = MockHardware(config)
    frames = mock.step(DT)
    names = {mock.codec.spec_by_id(m.arbitration_id).name: bus for bus, m in frames}
    assert names == {'ADC_LOADCELLS_A': 0, 'ADC_LOADCELLS_B': 0, 'ADC_LOADCELLS_C': 0,
                     'ENC_COUNTS_A': 0, 'ENC_COUNTS_B': 0, 'DAC_ACK': 1}
    sig = {}
    for s in decode_all(mock, frames).values():
        sig.update(s)
    assert set(CELL_SIGNALS) <= set(sig) and set(ENCODER_SIGNALS) <= set(sig)
    # both command frames are latched; the ack echoes DAC_COMMAND_A's counter
    cmd = make_command(mock, {'right_ankle_pitch': 1000, 'left_ankle_roll': -500}, counter=7)
    assert len(cmd) == 2
    mock.step(2 * DT, cmd)
    sig = decode_all(mock, mock.step(3 * DT))
    assert sig['DAC_ACK']['DACACK_LAST_COMMAND'] == 7
    truth = mock.truth()
    assert truth.dac_output_codes['right_ankle_pitch'] == 1000
    assert truth.dac_output_codes['left_ankle_roll'] == -500


def test_command_to_torque_chain_and_one_cycle_delay(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    mock.step(DT)
    code = 16384  # 5 V -> 1.5 A -> 0.0351 N m at the motor -> x 28 x 0.80
    expected_nm = 5.0 * 0.3 * 0.0234 * 28 * 0.80
    assert mock.drive.nm_per_code[JOINT_NAMES.index('left_ankle_pitch')] * code == \
        pytest.approx(expected_nm)
    mock.step(2 * DT, make_command(mock, {'left_ankle_pitch': code}, counter=1))
    t = mock.truth()
    assert t.dac_output_codes['left_ankle_pitch'] == code
    assert t.dac_applied_codes['left_ankle_pitch'] == 0, 'one-cycle actuation delay'
    assert t.motor_torque_nm['left_ankle_pitch'] == 0.0
    mock.step(3 * DT, make_command(mock, {'left_ankle_pitch': code}, counter=2))
    t = mock.truth()
    assert t.dac_applied_codes['left_ankle_pitch'] == code
    assert t.motor_torque_nm['left_ankle_pitch'] == pytest.approx(expected_nm)
    assert t.motor_torque_nm['right_ankle_pitch'] == 0.0


def test_zero_delay_applies_the_command_in_its_own_cycle(quiet_config, make_command):
    config = replace(quiet_config, motors=replace(quiet_config.motors, actuation_delay_cycles=0))
    mock = MockHardware(config)
    mock.step(DT, make_command(mock, {'leg_swing': -3000}, counter=1))
    t = mock.truth()
    assert t.dac_applied_codes['leg_swing'] == -3000
    assert t.motor_torque_nm['leg_swing'] == pytest.approx(
        -3000 * 10 / 32768 * 0.3 * 0.0234 * 111 * 0.72)


def test_ack_reports_counter_enable_and_saturation(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    sig = decode_all(mock, mock.step(DT))
    assert sig['DAC_ACK']['DACACK_STATUS'] & 0x02 == 0, 'disabled before any command'
    cmd = make_command(mock, {'left_ankle_roll': 32767, 'lateral_sway': -32768}, counter=42)
    sig = decode_all(mock, mock.step(2 * DT, cmd))
    ack = sig['DAC_ACK']
    assert ack['DACACK_LAST_COMMAND'] == 42
    assert ack['DACACK_STATUS'] == 0x02
    assert ack['DACACK_SATURATED'] == (1 << 0) | (1 << 5)
    # a command with the enable bit clear zeroes the outputs (not a fault)
    cmd = make_command(mock, {'left_ankle_roll': 32767}, counter=43, enabled=False)
    sig = decode_all(mock, mock.step(3 * DT, cmd))
    assert sig['DAC_ACK']['DACACK_STATUS'] == 0
    assert sig['DAC_ACK']['DACACK_LAST_COMMAND'] == 43
    assert mock.truth().dac_output_codes['left_ankle_roll'] == 0


def test_board_watchdog_zeroes_outputs_after_10_ms(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    for k in range(1, 6):
        mock.step(k * DT, make_command(mock, {'right_ankle_roll': 2000}, counter=k))
    # last command read at t = 5 ms; cycles 6..14 keep it, cycle 15 (10 ms later) trips
    for k in range(6, 15):
        sig = decode_all(mock, mock.step(k * DT))
        assert sig['DAC_ACK']['DACACK_STATUS'] == 0x02, k
        assert mock.truth().dac_output_codes['right_ankle_roll'] == 2000
    sig = decode_all(mock, mock.step(15 * DT))
    assert sig['DAC_ACK']['DACACK_STATUS'] == 0x04
    assert mock.truth().watchdog_tripped
    assert mock.truth().dac_output_codes['right_ankle_roll'] == 0
    mock.step(16 * DT)
    assert mock.truth().dac_applied_codes['right_ankle_roll'] == 0
    # the next command re-arms the board
    sig = decode_all(mock, mock.step(17 * DT, make_command(mock, {'right_ankle_roll': 5},
                                                           counter=9)))
    assert sig['DAC_ACK']['DACACK_STATUS'] == 0x02
    assert mock.truth().dac_output_codes['right_ankle_roll'] == 5


def test_dropped_dac_frame_holds_the_previous_command(quiet_config, make_command):
    config = quiet_config.with_faults(
        FaultSpec('drop_frame', 'DAC_COMMAND', start_s=0.0025, count=1))
    mock = MockHardware(config)
    mock.step(DT)
    mock.step(2 * DT, make_command(mock, {'left_ankle_pitch': 100}, counter=1))
    sig = decode_all(mock, mock.step(3 * DT, make_command(mock, {'left_ankle_pitch': 200},
                                                          counter=2)))
    assert sig['DAC_ACK']['DACACK_LAST_COMMAND'] == 1, 'the lost command is not acknowledged'
    assert mock.truth().dac_output_codes['left_ankle_pitch'] == 100
    assert mock.faults.counts['drop_frame'] == 1
    sig = decode_all(mock, mock.step(4 * DT, make_command(mock, {'left_ankle_pitch': 300},
                                                          counter=3)))
    assert sig['DAC_ACK']['DACACK_LAST_COMMAND'] == 3
    assert mock.truth().dac_output_codes['left_ankle_pitch'] == 300
    assert not mock.truth().watchdog_tripped


def test_bad_and_foreign_frames_are_counted_not_raised(quiet_config):
    mock = MockHardware(quiet_config)
    good = mock.step(DT)
    short = can.Message(arbitration_id=0x200, data=b'\x00' * 8, is_fd=True, is_extended_id=False)
    foreign = can.Message(arbitration_id=0x123, data=b'\x01')
    own = good[0][1]  # a sensor frame echoed back is not a command
    mock.step(2 * DT, [short, foreign, own])
    assert mock.stats.frames_received == 3
    assert mock.stats.frames_rejected == 1
    assert mock.stats.frames_ignored == 2
    assert mock.codec.counters.wrong_length == 1
    assert mock.stats.commands_applied == 0


def test_cycle_on_virtual_buses(quiet_config, make_command):
    channel = 'mock_test_cycle_fd'
    with can.Bus(interface='virtual', channel=channel, fd=True) as mock_bus, \
            can.Bus(interface='virtual', channel=channel, fd=True) as bridge_bus:
        mock = MockHardware(quiet_config, buses=[mock_bus])
        assert mock.cycle(DT) == 3
        received = [bridge_bus.recv(timeout=1.0) for _ in range(3)]
        assert [m.arbitration_id for m in received] == [0x100, 0x110, 0x201]
        assert bridge_bus.recv(timeout=0.0) is None
        for msg in make_command(mock, {'right_ankle_pitch': -1234}, counter=5):
            bridge_bus.send(msg)
        assert mock.cycle(2 * DT) == 3
        frames = [bridge_bus.recv(timeout=1.0) for _ in range(3)]
        ack = mock.codec.decode(frames[2])
        assert ack.signals['DACACK_LAST_COMMAND'] == 5
        assert mock.truth().dac_output_codes['right_ankle_pitch'] == -1234


def test_cycle_needs_buses_and_valid_times(quiet_config):
    mock = MockHardware(quiet_config)
    with pytest.raises(ValueError, match='needs buses'):
        mock.cycle(DT)
    mock.step(0.5)
    with pytest.raises(ValueError, match='must be finite'):
        mock.step(0.4)
    with pytest.raises(ValueError, match='must be finite'):
        mock.step(math.nan)
    with pytest.raises(ValueError, match='must be finite'):
        mock.step(2.0)
    assert len(mock.step(0.5)) == 3, 'same time: sample again'
    with pytest.raises(ValueError, match='a number of seconds'):
        mock.step('0.6')  # type: ignore[arg-type]


@pytest.mark.parametrize('kind', ['fd', 'classic'])
def test_fast_encoder_gives_the_codec_bytes(kind):
    mock = MockHardware(MockConfig(seed=4, layout=default_layout(kind)))
    for k in range(1, 4):
        for _, msg in mock.step(k * DT):
            name = mock.codec.spec_by_id(msg.arbitration_id).name
            values = mock.codec.decode(msg).signals
            ref = mock.codec.encode(name, values)
            assert bytes(msg.data) == bytes(ref.data)
            assert (msg.is_fd, msg.bitrate_switch, msg.is_extended_id, msg.dlc) == (
                ref.is_fd, ref.bitrate_switch, ref.is_extended_id, ref.dlc)
            assert bytes(mock.frames.encode(name, values).data) == bytes(ref.data)


class FlakyBus:
    """A bus stub whose recv and send fail (bus-off), then recover."""

    def __init__(self, failures: int) -> None:
        self.failures = failures
        self.sent: list[can.Message] = []

    def recv(self, timeout=None):
        if self.failures > 0:
            raise can.CanOperationError('bus off')
        return None

    def send(self, msg, timeout=None):
        if self.failures > 0:
            self.failures -= 1
            raise can.CanOperationError('bus off')
        self.sent.append(msg)


def test_bus_errors_are_counted_not_raised(quiet_config):
    bus = FlakyBus(failures=2)
    mock = MockHardware(quiet_config, buses=[bus])
    assert mock.cycle(DT) == 1, 'two of the three sends failed'
    assert mock.stats.send_errors == 2 and mock.stats.receive_errors == 1
    assert mock.cycle(2 * DT) == 3
    assert mock.stats.receive_errors == 1
    assert len(bus.sent) == 4


def test_bus_list_must_fit_the_layout(quiet_config):
    from hardware_bridge.mock import MockConfigError

    with pytest.raises(MockConfigError, match='1 bus'):
        MockHardware(quiet_config, buses=[FlakyBus(0), FlakyBus(0)])


def test_frames_carry_the_mock_time(quiet_config):
    mock = MockHardware(quiet_config)
    assert {m.timestamp for _, m in mock.step(0.004)} == {0.004}


def test_layout_without_byte_alignment_goes_through_the_codec(tmp_path):
    from hardware_bridge.mock import mock_config_from_dict

    dbc = Path(__file__).resolve().parents[3] / 'config' / 'biped_io_fd.dbc'
    text = dbc.read_text().replace('SG_ ADC_STATUS : 136|8@1+', 'SG_ ADC_STATUS : 140|4@1+')
    assert 'ADC_STATUS : 140|4@1+' in text
    (tmp_path / 'odd.dbc').write_text(text)
    config = mock_config_from_dict({
        'dbc_file': str(tmp_path / 'odd.dbc'), 'bus_names': ['can0'],
        'buses': {'can0': {'interface': 'virtual', 'channel': 'x', 'fd': True,
                           'bitrate': 1000000, 'data_bitrate': 5000000,
                           'messages': ['ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_COMMAND',
                                        'DAC_ACK']}},
        'load_cells': {'offset_spread_counts': 0.0, 'gain_spread': 0.0,
                       'noise_std_counts': 0.0}})
    mock = MockHardware(config)
    assert mock.codec.spec('ADC_LOADCELLS').struct_format is None
    for k in range(1, 3):
        sig = decode_all(mock, mock.step(k * DT))
    assert sig['ADC_LOADCELLS']['LC_R_RR'] == 10052
    assert sig['ADC_LOADCELLS']['ADC_COUNTER'] == 1


def test_the_mock_keeps_its_own_codec_counters():
    layout = default_layout('fd')
    mock = MockHardware(MockConfig(layout=layout))
    mock.step(DT, [can.Message(arbitration_id=0x200, data=b'\x00', is_fd=True,
                               is_extended_id=False)])
    assert mock.codec.counters.wrong_length == 1
    assert layout.codec.counters.wrong_length == 0, 'a bridge sharing the layout is unaffected'


def test_cycle_on_two_classic_buses(make_command):
    mock_config = MockConfig(layout=default_layout('classic'))
    with can.Bus(interface='virtual', channel='mock_t_sens') as m0, \
            can.Bus(interface='virtual', channel='mock_t_dac') as m1, \
            can.Bus(interface='virtual', channel='mock_t_sens') as b0, \
            can.Bus(interface='virtual', channel='mock_t_dac') as b1:
        mock = MockHardware(mock_config, buses=[m0, m1])
        for msg in make_command(mock, {'left_ankle_pitch': 321}, counter=9):
            b1.send(msg)
        assert mock.cycle(DT) == 6
        on0 = []
        while (msg := b0.recv(timeout=0.0)) is not None:
            on0.append(msg.arbitration_id)
        on1 = []
        while (msg := b1.recv(timeout=0.0)) is not None:
            on1.append(msg)
        assert on0 == [0x100, 0x101, 0x102, 0x110, 0x111]
        assert [m.arbitration_id for m in on1] == [0x201]
        assert mock.codec.decode(on1[0]).signals['DACACK_LAST_COMMAND'] == 9
        assert mock.truth().dac_output_codes['left_ankle_pitch'] == 321
