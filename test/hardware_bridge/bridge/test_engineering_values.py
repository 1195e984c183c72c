"""Bridge outputs from hand-packed bytes, values computed by hand: independent of the DBC.

The fake boards and the mock encode with the bridge's own DBC, so a wrong scale there
would cancel out. Here the frames are packed with `struct` from the board protocol as
documented (docs/hardware-bridge.md), the bridge's D/A frame is unpacked the same way, and
every engineering value is computed by hand from the YAML constants.
"""

from __future__ import annotations

import itertools
import math
import struct

import can
import pytest

from hardware_bridge.bridge import BridgeCore, load_bridge_config
from hardware_bridge.codec import ConfigError, find_config_file

_ids = itertools.count()


class HandBoards:
    """The FD boards, packed by hand from the documented frame layout.

    ADC 8 x u16 + counter + status (+2 pad) = 20 B, ENC 6 x u16 + counter + status (+2 pad)
    = 16 B, DAC_ACK counter, last command, status, saturated mask (4 B).
    """

    def __init__(self, prefix: str) -> None:
        self.bus = can.Bus(interface='virtual', channel=prefix + 'can0', fd=True)
        self.counter = 0
        self.last_command = 0
        self.enabled = False

    def send(self, cells: list[int], encoders: list[int]) -> None:
        c = self.counter % 256
        self.bus.send(can.Message(arbitration_id=0x100, is_extended_id=False, is_fd=True,
                                  bitrate_switch=True,
                                  data=struct.pack('<8HBB2x', *cells, c, 0)))
        self.bus.send(can.Message(arbitration_id=0x110, is_extended_id=False, is_fd=True,
                                  bitrate_switch=True,
                                  data=struct.pack('<6HBB2x', *[e % 65536 for e in encoders],
                                                   c, 0)))
        self.bus.send(can.Message(arbitration_id=0x201, is_extended_id=False, is_fd=True,
                                  bitrate_switch=True,
                                  data=struct.pack('<4B', c, self.last_command,
                                                   0x02 if self.enabled else 0, 0)))
        self.counter += 1

    def command(self) -> tuple[list[int], int, int]:
        """The bridge's last DAC_COMMAND: (6 signed codes, counter, status), by hand."""
        last = None
        while (m := self.bus.recv(0.0)) is not None:
            assert m.arbitration_id == 0x200 and len(m.data) == 16
            last = struct.unpack('<6hBB2x', bytes(m.data))
        assert last is not None
        self.last_command, self.enabled = last[6], bool(last[7] & 1)
        return list(last[:6]), last[6], last[7]

    def close(self) -> None:
        self.bus.shutdown()


@pytest.fixture
def hand_rig(request):
    made = []

    def make(yaml_path):
        config = load_bridge_config(yaml_path)
        prefix = f'hand{next(_ids)}-'
        boards = HandBoards(prefix)
        core = BridgeCore(config, lambda b: can.Bus(interface='virtual',
                                                    channel=prefix + b.channel, fd=b.fd))
        core.open(0.0)
        made.append((core, boards))
        return core, boards

    yield make
    for core, boards in made:
        core.close()
        boards.close()


def _run(core, boards, cells, encoders, k, efforts):
    boards.send(cells, encoders)
    out = core.cycle(k * 0.001)
    core.set_command(k * 0.001, core.joint_names, efforts)
    return out


def test_shipped_fd_dbc_values_by_hand(hand_rig) -> None:
    core, boards = hand_rig('hardware_bridge.yaml')
    cells = [5000] * 8
    enc = [100, 200, 300, 400, 500, 600]
    efforts = [0.0, 0.0, 1.0, -0.5, 10.0, 0.0]
    _run(core, boards, cells, enc, 0, efforts)
    boards.command()
    # Cells: (counts - 5000) * 0.001 N. Encoders: 2 pi (raw - raw0) / (2000 * gear).
    cells = [15000, 5000, 5000, 5000, 5000, 7000, 5000, 5000]
    enc = [100 - 330, 200, 300 + 140, 400, 500, 600 + 707]
    out = _run(core, boards, cells, enc, 1, efforts)
    assert out.faults == (), out.faults
    assert out.load_cells.data == pytest.approx([10.0, 0, 0, 0, 0, 2.0, 0, 0], abs=1e-12)
    assert out.left_wrench.force[2] == pytest.approx(10.0)
    # Mx = sum y f = 0.04 * 10, My = -sum x f = -0.07 * 10 (left_front_left at (0.07, 0.04))
    assert out.left_wrench.torque == pytest.approx((0.4, -0.7, 0.0))
    q = out.joint_state.position
    assert q[0] == pytest.approx(-2 * math.pi * 330 / (2000 * 66))
    assert q[2] == pytest.approx(2 * math.pi * 140 / (2000 * 28))
    assert q[5] == pytest.approx(2 * math.pi * 707 / (2000 * 111))
    # D/A: k = 10 V / 32768 * 0.3 A/V * 0.0234 N m/A * gear * efficiency per code.
    codes, counter, status = boards.command()
    k_pitch = 10 / 32768 * 0.3 * 0.0234 * 28 * 0.80
    k_swing = 10 / 32768 * 0.3 * 0.0234 * 111 * 0.72
    assert status == 1 and counter == 1
    assert codes == [0, 0, round(1.0 / k_pitch), round(-0.5 / k_pitch), round(4.0 / k_swing), 0]
    assert codes[2] == 20838 and codes[4] == 23362  # 1 N m / 4.7988e-5, 4 N m / 1.7122e-4


def test_cell_scale_and_offset_from_the_dbc_by_hand(hand_rig, tmp_path) -> None:
    """A test DBC whose LC_L_FL is (2, -1000) and LC_R_RR (0.5, 100): counts = raw * s + o."""
    dbc = find_config_file('biped_io_fd.dbc').read_text()
    for old, new in (('SG_ LC_L_FL : 0|16@1+ (1,0)', 'SG_ LC_L_FL : 0|16@1+ (2,-1000)'),
                     ('SG_ LC_R_RR : 112|16@1+ (1,0)', 'SG_ LC_R_RR : 112|16@1+ (0.5,100)')):
        assert old in dbc
        dbc = dbc.replace(old, new)
    (tmp_path / 'biped_io_fd.dbc').write_text(dbc)
    yaml = find_config_file('hardware_bridge.yaml').read_text()
    (tmp_path / 'hb.yaml').write_text(yaml)
    core, boards = hand_rig(tmp_path / 'hb.yaml')
    # raw 3000 -> 2 * 3000 - 1000 = 5000 counts (0 N); raw 9800 -> 0.5 * 9800 + 100 = 5000
    cells = [3000, 5000, 5000, 5000, 5000, 5000, 5000, 9800]
    enc = [0] * 6
    out = _run(core, boards, cells, enc, 0, [0.0] * 6)
    boards.command()
    out = _run(core, boards, cells, enc, 1, [0.0] * 6)
    assert out.load_cells.data == pytest.approx([0.0] * 8, abs=1e-12)
    # raw 8000 -> 15000 counts -> 10 N; raw 23800 -> 12000 counts -> 7 N
    cells = [8000, 5000, 5000, 5000, 5000, 5000, 5000, 23800]
    out = _run(core, boards, cells, enc, 2, [0.0] * 6)
    assert out.faults == (), out.faults
    assert out.load_cells.data == pytest.approx([10.0, 0, 0, 0, 0, 0, 0, 7.0], abs=1e-12)
    # right_rear_right at (-0.07, -0.04): Mx = -0.04 * 7, My = 0.07 * 7
    assert out.right_wrench.torque == pytest.approx((-0.28, 0.49, 0.0))


@pytest.mark.parametrize(('old', 'new', 'key'), [
    ('SG_ ENC_L_ANKLE_PITCH : 32|16@1+ (1,0)', 'SG_ ENC_L_ANKLE_PITCH : 32|16@1+ (4,0)',
     'encoder_signals[2]'),
    ('SG_ DAC_L_ANKLE_PITCH : 32|16@1- (1,0)', 'SG_ DAC_L_ANKLE_PITCH : 32|16@1- (2,0)',
     'dac_signals[2]'),
])
def test_scaled_encoder_or_dac_signal_refused(tmp_path, old, new, key) -> None:
    dbc = find_config_file('biped_io_fd.dbc').read_text()
    assert old in dbc
    (tmp_path / 'biped_io_fd.dbc').write_text(dbc.replace(old, new))
    (tmp_path / 'hb.yaml').write_text(find_config_file('hardware_bridge.yaml').read_text())
    with pytest.raises(ConfigError, match='must be raw integers') as info:
        load_bridge_config(tmp_path / 'hb.yaml')
    assert info.value.key == key
