"""Bus load: worst-case frame lengths against hand counts, budget refusal, shipped layouts."""

from __future__ import annotations

import textwrap

import pytest

from hardware_bridge.codec import (
    BusLoadError,
    ConfigError,
    classic_frame_bits,
    fd_frame_bits,
    find_config_file,
    frame_time_s,
    load_bus_layout,
)


def test_classic_frame_bits_hand_count() -> None:
    # 8 bytes, 11-bit id: stuffable SOF..CRC = 1+11+1+1+1+4+64+15 = 98 bits,
    # worst-case stuff bits floor(97/4) = 24, then 1+2+7+3 = 13 fixed bits: 135.
    assert classic_frame_bits(8) == 98 + 24 + 13 == 135
    # 4 bytes: 66 stuffable + floor(65/4) = 16 + 13 = 95; 0 bytes: 34 + 8 + 13 = 55.
    assert classic_frame_bits(4) == 95
    assert classic_frame_bits(6) == 82 + 20 + 13
    assert classic_frame_bits(0) == 55
    # 29-bit id, 8 bytes: 118 stuffable + 29 + 13 = 160.
    assert classic_frame_bits(8, extended_id=True) == 160
    with pytest.raises(ValueError, match=r'0\.\.8'):
        classic_frame_bits(9)


def test_fd_frame_bits_hand_count() -> None:
    # 20 bytes (CRC21). Nominal: SOF 1 + id 11 + RRS/IDE/FDF/res/BRS 5 = 17, stuff in it
    # floor(16/4) = 4, tail CRC delim + ACK + ACK delim + EOF 7 + IFS 3 = 13 -> 34.
    # Data: ESI 1 + DLC 4 + 160 = 165; dynamic stuff over the 182 bits SOF..data
    # floor(181/4) = 45, minus the 4 counted above = 41; stuff count 4; CRC 21;
    # fixed stuff ceil(25/4) = 7 -> 165 + 41 + 4 + 21 + 7 = 238.
    assert fd_frame_bits(20) == (34, 238)
    # 16 bytes (CRC17): data 133 + (floor(149/4) - 4 = 33) + 4 + 17 + ceil(21/4) = 6 -> 193.
    assert fd_frame_bits(16) == (34, 193)
    # 4 bytes: 37 + (floor(53/4) - 4 = 9) + 4 + 17 + 6 = 73.
    assert fd_frame_bits(4) == (34, 73)
    with pytest.raises(ValueError, match='not a CAN FD data length'):
        fd_frame_bits(10)
    # At 1 Mbit/s nominal, 2 Mbit/s data: 34 us + 119 us.
    assert frame_time_s(20, fd=True, bitrate=1_000_000, data_bitrate=2_000_000) == pytest.approx(
        153e-6
    )
    # No bit-rate switch: everything at the nominal rate.
    assert frame_time_s(20, fd=True, bitrate=1_000_000) == pytest.approx(272e-6)


def test_shipped_fd_layout_fits_one_bus() -> None:
    layout = load_bus_layout('hardware_bridge.yaml')
    (load,) = layout.check_budget()
    # Hand sum at 1 kHz: 153 + 2 x 130.5 + 70.5 us = 484.5 us per 1 ms.
    assert load.load_percent == pytest.approx(48.45)
    assert load.within_budget and load.budget_percent == 70.0
    names = [f.name for f in load.frames]
    assert names == ['ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_COMMAND', 'DAC_ACK']


def test_shipped_classic_layout_split_over_two_buses() -> None:
    layout = load_bus_layout('hardware_bridge_classic.yaml')
    bus0, bus1 = layout.check_budget()
    # bus 0: 4 x 8-byte (135 bits) + 1 x 6-byte (115 bits) = 655 us per ms at 1 Mbit/s.
    assert bus0.load_percent == pytest.approx(65.5)
    # bus 1: 2 x 135 + 95 = 365 us per ms.
    assert bus1.load_percent == pytest.approx(36.5)
    assert layout.bus_of('DAC_ACK').name == 'can1'
    assert layout.bus_of('ENC_COUNTS_B').name == 'can0'


def _write_classic_one_bus(tmp_path, budget: float = 70.0):
    path = tmp_path / 'one_bus.yaml'
    (tmp_path / 'biped_io_classic.dbc').write_text(
        find_config_file('biped_io_classic.dbc').read_text())
    path.write_text(
        textwrap.dedent(
            f"""\
            hardware_bridge:
              ros__parameters:
                dbc_file: biped_io_classic.dbc
                loop_rate_hz: 1000.0
                bus_names: [can0]
                buses:
                  can0:
                    interface: socketcan
                    channel: can0
                    bitrate: 1000000
                    load_budget_percent: {budget}
                    messages: [ADC_LOADCELLS_A, ADC_LOADCELLS_B, ADC_LOADCELLS_C, ENC_COUNTS_A,
                               ENC_COUNTS_B, DAC_COMMAND_A, DAC_COMMAND_B, DAC_ACK]
            """
        )
    )
    return path


def test_classic_on_one_bus_is_refused_with_the_numbers(tmp_path) -> None:
    path = _write_classic_one_bus(tmp_path)
    with pytest.raises(BusLoadError) as info:
        load_bus_layout(path)
    text = str(info.value)
    # 655 + 365 = 1020 us per 1 ms cycle: 102 % of the bus.
    assert "bus 'can0'" in text and 'load 102.0 %' in text and 'budget 70.0 %' in text
    assert 'DAC_COMMAND_B' in text and 'ADC_LOADCELLS_C (6 B' in text
    # Without the check it loads, and a 100 % budget still refuses it.
    layout = load_bus_layout(path, check_budget=False)
    assert layout.bus_loads()[0].load_percent == pytest.approx(102.0)
    with pytest.raises(BusLoadError):
        load_bus_layout(_write_classic_one_bus(tmp_path, budget=100.0))


@pytest.mark.parametrize(
    ('edit', 'key'),
    [
        (('bitrate: 1000000', 'bitrate: fast'), 'buses.can0.bitrate'),
        (('bitrate: 1000000', 'bitrate: 5000000'), 'buses.can0.bitrate'),
        (
            ('load_budget_percent: 70.0', 'load_budget_percent: .nan'),
            'buses.can0.load_budget_percent',
        ),
        (('dbc_file: biped_io_classic.dbc', 'dbc_file: nope.dbc'), 'dbc_file'),
        (('ADC_LOADCELLS_A,', 'NOT_A_MESSAGE,'), 'buses'),
        (('bus_names: [can0]', 'bus_names: [can0, can0]'), 'bus_names'),
        (('channel: can0', 'channel: 7'), 'buses.can0.channel'),
    ],
)
def test_bad_layout_names_the_key(tmp_path, edit, key) -> None:
    path = _write_classic_one_bus(tmp_path)
    path.write_text(path.read_text().replace(*edit))
    with pytest.raises(ConfigError) as info:
        load_bus_layout(path, check_budget=False)
    assert info.value.key == key
    assert key in str(info.value)


def test_fd_frame_on_classic_bus_refused(tmp_path) -> None:
    src = load_bus_layout('hardware_bridge.yaml').dbc_path.parent / 'hardware_bridge.yaml'
    path = tmp_path / 'x.yaml'
    (tmp_path / 'biped_io_fd.dbc').write_text(find_config_file('biped_io_fd.dbc').read_text())
    path.write_text(src.read_text().replace('fd: true', 'fd: false').replace(
        'data_bitrate: 2000000', 'data_bitrate: 1000000'))
    with pytest.raises(ConfigError, match='CAN FD frame on a classic bus'):
        load_bus_layout(path)
