"""The mock's YAML loader and scenario profiles: defaults, bad keys and values named clearly."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hardware_bridge.codec import find_config_file
from hardware_bridge.mock import (
    DEFAULT_JOINTS,
    MockConfig,
    MockConfigError,
    MockHardware,
    PiecewiseLinear,
    RobotParams,
    Scenario,
    load_mock_config,
    mock_config_from_dict,
)


def write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'mock.yaml'
    path.write_text(body)
    return path


def test_shipped_yaml_holds_the_defaults():
    config = load_mock_config()
    default = MockConfig()
    assert config.robot == default.robot
    assert config.load_cells == default.load_cells
    assert config.motors == default.motors
    assert dict(config.joints) == DEFAULT_JOINTS
    assert config.faults == ()
    assert config.robot.total_mass_kg == pytest.approx(4.12)
    assert [b.messages for b in config.layout.buses] == [
        ('ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_COMMAND', 'DAC_ACK')]


def test_yaml_scenario_faults_and_classic_layout(tmp_path):
    (tmp_path / 'biped_io_classic.dbc').write_text(
        find_config_file('biped_io_classic.dbc').read_text())
    path = write(tmp_path, """
mock_hardware:
  ros__parameters:
    seed: 7
    dbc_file: biped_io_classic.dbc
    bus_names: [a, b]
    buses:
      a: {interface: virtual, channel: s, bitrate: 1000000,
          messages: [ADC_LOADCELLS_A, ADC_LOADCELLS_B, ADC_LOADCELLS_C, ENC_COUNTS_A, ENC_COUNTS_B]}
      b: {interface: virtual, channel: d, bitrate: 1000000,
          messages: [DAC_COMMAND_A, DAC_COMMAND_B, DAC_ACK]}
    robot: {initial_sagittal_theta_rad: 0.157}
    joints:
      left_ankle_pitch: {coulomb_nm: 0.05}
    scenario:
      ground_pitch: {times_s: [0.0, 10.0, 10.5], values_rad: [-0.11, -0.11, 0.0]}
      push_y: 1.5
    faults:
      stuck: {kind: stuck_cell, target: left_rear_left, start_s: 5.0}
      lost: {kind: drop_frame, target: DAC_COMMAND_B, start_s: 3.0, count: 1}
""")
    config = load_mock_config(path)
    assert config.seed == 7
    assert config.robot.initial_sagittal_theta_rad == 0.157
    assert config.joints['left_ankle_pitch'].coulomb_nm == 0.05
    assert config.joints['left_ankle_pitch'].gear_ratio == 28.0, 'other fields keep defaults'
    assert config.scenario.ground_pitch(10.25) == pytest.approx(-0.055)
    assert config.scenario.push_y(3.0) == 1.5
    assert [f.kind for f in config.faults] == ['stuck_cell', 'drop_frame']
    mock = MockHardware(config)
    assert {bus for bus, _ in mock.step(0.001)} == {0, 1}


@pytest.mark.parametrize(('body', 'match'), [
    ('robot: {com_hieght_m: 0.2}', r"robot: unknown key\(s\) \['com_hieght_m'\]"),
    ('robot: {com_height_m: -1.0}', r'robot.com_height_m = -1.0 is outside'),
    ('robot: {body_mass_kg: .nan}', r'robot.body_mass_kg = nan is outside'),
    ('robot: {sole_y_m: 0.03}', r'sole_y_m .* must exceed'),
    ('load_cells: {noise_std_counts: fast}', r'load_cells.noise_std_counts must be a number'),
    ('motors: {dac_bits: 20}', r'motors.dac_bits must be an integer in \[1, 16\]'),
    ('motors: {actuation_delay_cycles: 1.5}', r'motors.actuation_delay_cycles'),
    ('joints: {knee: {gear_ratio: 2.0}}', r"joints: unknown joint\(s\) \['knee'\]"),
    ('joints: {leg_swing: {efficiency: 1.5}}', r'joints.leg_swing: joint.efficiency'),
    ('joints: {leg_swing: {encoder_sign: 0.5}}', r'encoder_sign must be \+1 or -1'),
    ('scenario: {ground_yaw: 0.1}', r"unknown profile 'ground_yaw'"),
    ('scenario: {ground_pitch: {times_s: [0, 1], values_rad: [0.0]}}', r'2 times but 1 values'),
    ('scenario: {ground_pitch: {times_s: [1, 0], values_rad: [0, 0]}}', r'must not decrease'),
    ('scenario: {ground_pitch: {times_s: [0], values_n: [0]}}', r"unknown key\(s\) \['values_n'\]"),
    ('scenario: {ground_roll: 1.2}', r'exceeds the limit 0.6'),
    ('scenario: {push_x: {times_s: [0], values_n: [1000]}}', r'exceeds the limit 400'),
    ('faults: {f1: {kind: stuck_cell, target: left_rear_left, strat_s: 1.0}}',
     r"faults.f1: unknown key\(s\) \['strat_s'\]"),
    ('faults: {f1: {kind: stuck_cell, target: left_rear_left}}', r'faults.f1: missing start_s'),
    ('seed: -3', r'seed must be an integer'),
    ('speed: 3', r"unknown parameter\(s\) \['speed'\]"),
    ('dbc_file: nowhere.dbc\n    bus_names: [a]', r'dbc_file'),
])
def test_bad_keys_and_values_are_named(tmp_path, body, match):
    path = write(tmp_path, f'mock_hardware:\n  ros__parameters:\n    {body}\n')
    with pytest.raises(MockConfigError, match=match) as info:
        load_mock_config(path)
    assert str(path) in str(info.value), 'the message names the file'


@pytest.mark.parametrize(('text', 'match'), [
    ('mock_hardware: [1, 2]\n', 'no top-level'),
    ('other_node:\n  ros__parameters: {}\n', 'no top-level'),
    ('mock_hardware:\n  params: {}\n', 'no mock_hardware.ros__parameters'),
    ('mock_hardware: {ros__parameters: {robot: [1, 2]}}\n', 'robot must be a mapping'),
    ('mock_hardware:\n  ros__parameters:\n    robot: {a: 1\n', 'invalid YAML'),
])
def test_malformed_files_are_refused(tmp_path, text, match):
    with pytest.raises(MockConfigError, match=match):
        load_mock_config(write(tmp_path, text))


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(MockConfigError, match='not found'):
        load_mock_config(tmp_path / 'absent.yaml')


def test_from_dict_and_direct_construction_validate():
    config = mock_config_from_dict({'robot': {'ankle_height_m': 0.0}})
    assert config.robot.ankle_height_m == 0.0
    with pytest.raises(MockConfigError, match='joints: missing'):
        MockConfig(joints={'leg_swing': DEFAULT_JOINTS['leg_swing']})
    with pytest.raises(MockConfigError, match=r'robot\.max_step_s'):
        RobotParams(max_step_s=0.5)
    with pytest.raises(MockConfigError, match='must be a MockConfig'):
        MockHardware(config={'seed': 1})  # type: ignore[arg-type]


def test_piecewise_linear_profile():
    p = PiecewiseLinear([0.0, 10.0, 10.0, 12.0], [1.0, 1.0, 3.0, 5.0])
    assert p(-1.0) == 1.0
    assert p(5.0) == 1.0
    assert p(9.999) == 1.0
    assert p(10.0) == 3.0, 'a step: the second value holds from its time on'
    assert p(11.0) == pytest.approx(4.0)
    assert p.rate(11.0) == pytest.approx(1.0)
    assert p(20.0) == 5.0 and p.rate(20.0) == 0.0
    with pytest.raises(MockConfigError, match='at least one'):
        PiecewiseLinear([], [])
    with pytest.raises(MockConfigError, match='finite'):
        PiecewiseLinear([0.0], [math.inf])
    with pytest.raises(MockConfigError, match='three breakpoints'):
        PiecewiseLinear([1.0, 1.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(MockConfigError, match='must be a number'):
        PiecewiseLinear(['a'], [0.0])
    with pytest.raises(MockConfigError, match='must be a PiecewiseLinear'):
        Scenario(ground_pitch=0.1)  # type: ignore[arg-type]


def test_missing_dbc_beside_the_yaml_is_refused(tmp_path):
    path = write(tmp_path, 'mock_hardware:\n  ros__parameters:\n    dbc_file: biped_io_fd.dbc\n'
                 '    bus_names: [a]\n    buses:\n      a: {interface: virtual, channel: s, '
                 'fd: true, bitrate: 1000000, data_bitrate: 2000000, messages: [ADC_LOADCELLS]}\n')
    with pytest.raises(MockConfigError, match=f'not found: {tmp_path / "biped_io_fd.dbc"}'):
        load_mock_config(path)


def test_invalid_yaml_error_is_one_line(tmp_path):
    path = write(tmp_path, 'mock_hardware:\n  ros__parameters:\n    robot: {a: 1\n')
    with pytest.raises(MockConfigError) as info:
        load_mock_config(path)
    assert '\n' not in str(info.value)
    assert str(info.value).startswith(f'{path}:4:1: invalid YAML: ')
