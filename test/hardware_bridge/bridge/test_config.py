"""Bridge configuration: the shipped YAMLs load; bad values are refused naming the key."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hardware_bridge
from hardware_bridge.bridge import load_bridge_config
from hardware_bridge.codec import CONFIG_DIR_ENV, ConfigError, config_search_dirs, find_config_file


def test_shipped_configs_use_the_robot_constants() -> None:
    cfg = load_bridge_config()
    assert cfg.loop_rate_hz == 1000.0 and cfg.command_timeout_s == 0.005
    assert cfg.load_cells.newtons_per_count == (0.001,) * 8
    assert cfg.load_cells.offset_counts == (5000.0,) * 8
    assert [e.gear_ratio for e in cfg.encoders] == [66, 66, 28, 28, 111, 111]
    assert {e.counts_per_motor_rev for e in cfg.encoders} == {2000}
    assert [d.efficiency for d in cfg.dacs] == [0.75, 0.75, 0.80, 0.80, 0.72, 0.72]
    assert [d.torque_limit_nm for d in cfg.dacs] == [2.5, 2.5, 1.2, 1.2, 4.0, 4.0]
    assert cfg.dacs[0].torque_constant_nm_per_a == 0.0234
    assert cfg.dacs[0].amplifier_gain_a_per_v == 0.3
    classic = load_bridge_config('hardware_bridge_classic.yaml')
    assert [b.name for b in classic.layout.buses] == ['can0', 'can1']
    assert classic.joint_names == cfg.joint_names


def test_joint_and_cell_names_match_the_model() -> None:
    from biped_common.joints import CELL_NAMES, JOINT_NAMES

    cfg = load_bridge_config()
    assert cfg.joint_names == JOINT_NAMES
    assert cfg.cell_names == CELL_NAMES


def _edited(tmp_path, old: str, new: str):
    src = find_config_file('hardware_bridge.yaml').read_text()
    assert old in src, old
    path = tmp_path / 'hb.yaml'
    path.write_text(src.replace(old, new, 1))
    dbc = tmp_path / 'biped_io_fd.dbc'  # the DBC is looked up beside the YAML only
    if not dbc.exists():
        dbc.write_text(find_config_file('biped_io_fd.dbc').read_text())
    return path


@pytest.mark.parametrize(
    ('old', 'new', 'key'),
    [
        ('command_timeout_s: 0.005', 'command_timeout_s: .nan', 'command_timeout_s'),
        ('command_timeout_s: 0.005', 'command_timeout_s: -1.0', 'command_timeout_s'),
        ('board_silent_cycles: 5', 'board_silent_cycles: 0', 'board_silent_cycles'),
        ('board_silent_cycles: 5', 'board_silent_cycles: 2.5', 'board_silent_cycles'),
        ('efficiency: [0.75, 0.75,', 'efficiency: [1.75, 0.75,', 'dac.efficiency[0]'),
        ('torque_limit_nm: [2.5, 2.5, 1.2, 1.2, 4.0, 4.0]', 'torque_limit_nm: [2.5, 2.5]',
         'dac.torque_limit_nm'),
        ('gear_ratio: [66.0,', 'gear_ratio: [.inf,', 'encoders.gear_ratio[0]'),
        ('sign: [1.0,', 'sign: [2.0,', 'encoders.sign[0]'),
        ('velocity_cutoff_hz: 50.0', 'velocity_cutoff_hz: 0.0', 'encoders.velocity_cutoff_hz'),
        ('ENC_L_ANKLE_ROLL, ENC_R', 'ENC_NOPE, ENC_R', 'encoder_signals[0]'),
        ('DAC_L_ANKLE_ROLL, DAC_R', 'ENC_L_ANKLE_ROLL, DAC_R', 'dac_signals[0]'),
        ('cell_signals: [LC_L_FL,', 'cell_signals: [LC_L_FR,', 'cell_signals'),
        ('left_front_left, left_front_right', 'front_left, left_front_right', 'cell_names'),
        ('dac_ack_message: DAC_ACK', 'dac_ack_message: DAC_NACK', 'dac_ack_message'),
        ('partner_joints: [right_ankle_roll,', 'partner_joints: [left_ankle_roll,',
         'encoders.partner_joints[0]'),
        ('code_min: -32768', 'code_min: -40000', 'dac.code_min'),
        ('stuck_cycles: 50', 'stuck_cycles: 1', 'load_cells.stuck_cycles'),
        ('x_in_sole_m: [0.07,', 'x_in_sole_m: [7.0,', 'load_cells.x_in_sole_m[0]'),
    ],
)
def test_bad_parameter_names_the_key(tmp_path, old, new, key) -> None:
    with pytest.raises(ConfigError) as info:
        load_bridge_config(_edited(tmp_path, old, new))
    assert info.value.key == key, str(info.value)
    assert f"'hardware_bridge.ros__parameters.{key}'" in str(info.value)


def test_missing_file_and_section(tmp_path) -> None:
    with pytest.raises(ConfigError, match='not found'):
        load_bridge_config(tmp_path / 'nope.yaml')
    path = tmp_path / 'x.yaml'
    path.write_text('other_node:\n  ros__parameters: {}\n')
    with pytest.raises(ConfigError, match="no top-level 'hardware_bridge' section"):
        load_bridge_config(path)
    path.write_text('hardware_bridge: [1, 2\n')
    with pytest.raises(ConfigError, match='invalid YAML'):
        load_bridge_config(path)


def test_config_dir_env_var(tmp_path, monkeypatch) -> None:
    src = find_config_file('hardware_bridge.yaml').read_text()
    (tmp_path / 'hardware_bridge.yaml').write_text(src.replace('board_silent_cycles: 5',
                                                               'board_silent_cycles: 3'))
    (tmp_path / 'biped_io_fd.dbc').write_text(find_config_file('biped_io_fd.dbc').read_text())
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    assert config_search_dirs()[0] == tmp_path
    assert find_config_file('hardware_bridge.yaml') == tmp_path / 'hardware_bridge.yaml'
    assert load_bridge_config().board_silent_cycles == 3
    with pytest.raises(ConfigError, match='not found in'):
        find_config_file('no_such.yaml')


def test_config_found_in_a_sourced_ros_workspace(tmp_path, monkeypatch) -> None:
    # A colcon install space: <ws>/install/biped_balance/share/biped_balance/config, on
    # AMENT_PREFIX_PATH once the workspace is sourced (sys.prefix is then /usr).
    prefix = tmp_path / 'install' / 'biped_balance'
    share = prefix / 'share' / 'biped_balance' / 'config'
    share.mkdir(parents=True)
    (share / 'only_in_workspace.yaml').write_text('x: 1\n')
    monkeypatch.delenv(CONFIG_DIR_ENV, raising=False)
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'/opt/ros/jazzy{os.pathsep}{prefix}')
    assert share in config_search_dirs()
    assert find_config_file('only_in_workspace.yaml') == share / 'only_in_workspace.yaml'


def test_config_found_beside_a_prefix_install(tmp_path) -> None:
    # `pip install --prefix P` (or colcon) puts the package in P/lib/pythonX.Y/site-packages
    # and the config in P/share/biped_balance/config: found from the package's own location.
    prefix = tmp_path / 'prefix'
    site = prefix / 'lib' / 'python3.12' / 'site-packages'
    shutil.copytree(Path(hardware_bridge.__file__).parent, site / 'hardware_bridge')
    share = prefix / 'share' / 'biped_balance' / 'config'
    share.mkdir(parents=True)
    (share / 'only_in_prefix.yaml').write_text('x: 1\n')
    code = ('from hardware_bridge.codec import find_config_file; '
            "print(find_config_file('only_in_prefix.yaml'))")
    env = {k: v for k, v in os.environ.items() if k not in (CONFIG_DIR_ENV, 'AMENT_PREFIX_PATH')}
    env['PYTHONPATH'] = str(site)
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True, cwd=tmp_path)
    assert Path(out.stdout.strip()) == share / 'only_in_prefix.yaml'


def test_dac_code_limits_checked_against_the_dbc_range(tmp_path) -> None:
    dbc = find_config_file('biped_io_fd.dbc').read_text()
    old = 'SG_ DAC_LEG_SWING : 64|16@1- (1,0) [0|0]'
    assert old in dbc
    (tmp_path / 'biped_io_fd.dbc').write_text(
        dbc.replace(old, 'SG_ DAC_LEG_SWING : 64|16@1- (1,0) [-20000|20000]'))
    src = find_config_file('hardware_bridge.yaml').read_text()
    path = tmp_path / 'hb.yaml'
    path.write_text(src)
    with pytest.raises(ConfigError, match=r'code -32768 is outside the DBC range '
                                          r'\[-20000.0, 20000.0\] of signal DAC_LEG_SWING') as e:
        load_bridge_config(path)
    assert e.value.key == 'dac.code_min'
    path.write_text(src.replace('code_min: -32768', 'code_min: -20000')
                    .replace('code_max: 32767', 'code_max: 20000'))
    cfg = load_bridge_config(path)
    assert cfg.dacs[4].code_max == 20000


def test_long_shutdown_without_its_give_up_bound_loads(tmp_path) -> None:
    # shutdown_max_cycles defaults to max(200, 2 * shutdown_zero_cycles): a user raising
    # only the zero cycles must not be refused on a key they never wrote.
    src = find_config_file('hardware_bridge.yaml').read_text()
    lines = [ln for ln in src.splitlines() if 'shutdown_max_cycles' not in ln]
    text = '\n'.join(lines).replace('shutdown_zero_cycles: 10', 'shutdown_zero_cycles: 500')
    assert 'shutdown_zero_cycles: 500' in text
    (tmp_path / 'biped_io_fd.dbc').write_text(find_config_file('biped_io_fd.dbc').read_text())
    path = tmp_path / 'hb.yaml'
    path.write_text(text)
    cfg = load_bridge_config(path)
    assert cfg.shutdown_zero_cycles == 500 and cfg.shutdown_max_cycles == 1000


def test_frame_read_bound_below_twice_the_frames_per_cycle_refused(tmp_path) -> None:
    # The FD bus receives 3 frames a cycle (ADC, ENC, DAC_ACK): a bound of 3 would read a
    # full queue as a backlog every cycle and never enable the torque.
    src = find_config_file('hardware_bridge.yaml').read_text()
    (tmp_path / 'biped_io_fd.dbc').write_text(find_config_file('biped_io_fd.dbc').read_text())
    path = tmp_path / 'hb.yaml'
    path.write_text(src.replace('max_frames_per_cycle: 64', 'max_frames_per_cycle: 3'))
    with pytest.raises(ConfigError, match='max_frames_per_cycle') as e:
        load_bridge_config(path)
    assert 'minimum 6' in str(e.value)
    path.write_text(src.replace('max_frames_per_cycle: 64', 'max_frames_per_cycle: 6'))
    assert load_bridge_config(path).max_frames_per_cycle == 6


def test_missing_dbc_is_an_error_naming_the_path(tmp_path) -> None:
    """A YAML whose DBC is missing beside it must not fall back to the shipped DBC."""
    src = find_config_file('hardware_bridge.yaml').read_text()
    path = tmp_path / 'hb.yaml'
    path.write_text(src)  # dbc_file: biped_io_fd.dbc, the shipped name, absent here
    with pytest.raises(ConfigError) as info:
        load_bridge_config(path)
    assert info.value.key == 'dbc_file'
    assert f'DBC file not found: {tmp_path / "biped_io_fd.dbc"}' in str(info.value)
    path.write_text(src.replace('dbc_file: biped_io_fd.dbc', 'dbc_file: sub/mine.dbc'))
    with pytest.raises(ConfigError, match=f'not found: {tmp_path / "sub" / "mine.dbc"}'):
        load_bridge_config(path)
    (tmp_path / 'sub').mkdir()
    (tmp_path / 'sub' / 'mine.dbc').write_text(find_config_file('biped_io_fd.dbc').read_text())
    assert load_bridge_config(path).layout.dbc_path == tmp_path / 'sub' / 'mine.dbc'


@pytest.mark.parametrize(
    ('old', 'new', 'key', 'text'),
    [
        ('command_timeout_s: 0.005', 'command_timout_s: 0.5', 'command_timout_s',
         "unknown parameter, did you mean 'command_timeout_s'?"),
        ('frozen_cycles: 100', 'frozen_cycle: 100', 'encoders.frozen_cycle',
         "unknown parameter, did you mean 'encoders.frozen_cycles'?"),
        ('load_budget_percent: 70.0', 'load_budget_percnt: 70.0',
         'buses.can0.load_budget_percnt',
         "unknown parameter, did you mean 'buses.can0.load_budget_percent'?"),
        ('max_counter_gap: 6', 'max_counter_gap: 6\n    colour: blue', 'colour',
         'unknown parameter'),
    ],
)
def test_unknown_or_misspelt_key_refused(tmp_path, old, new, key, text) -> None:
    with pytest.raises(ConfigError) as info:
        load_bridge_config(_edited(tmp_path, old, new))
    assert info.value.key == key
    assert f"'hardware_bridge.ros__parameters.{key}': {text}" in str(info.value)


def test_ros_common_parameters_are_not_unknown(tmp_path) -> None:
    path = _edited(tmp_path, 'max_counter_gap: 6', 'max_counter_gap: 6\n    use_sim_time: true')
    assert load_bridge_config(path).max_counter_gap == 6


SPEED = 'max_joint_speed_radps: 20.0'


def test_encoder_counter_width_and_max_step(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r'a step of 40000 counts per cycle must be below half '
                                          r'the 16-bit counter range \(32768\)') as info:
        load_bridge_config(_edited(tmp_path, SPEED, 'max_step_counts: 40000'))
    assert info.value.key == 'encoders.max_step_counts'
    with pytest.raises(ConfigError, match='12 bits, but DBC signal ENC_L_ANKLE_ROLL '
                                          r'\(left_ankle_roll\) is 16 bits wide'):
        load_bridge_config(_edited(tmp_path, SPEED, f'{SPEED}\n      counter_bits: 12'))
    cfg = load_bridge_config(_edited(tmp_path, SPEED, f'{SPEED}\n      counter_bits: 16'))
    assert {c.counter_bits for c in cfg.encoders} == {16}
    # An explicit max_step_counts applies to every joint.
    cfg = load_bridge_config(_edited(tmp_path, SPEED, 'max_step_counts: 300'))
    assert cfg.max_step_counts == (300,) * 6


def test_max_step_derived_from_the_joint_speed() -> None:
    """ceil(20 rad/s * 2000 * gear / (2 pi) / 1000 Hz), computed here by hand per gear."""
    cfg = load_bridge_config('hardware_bridge.yaml')
    # gear 66: 420.17 -> 421; gear 28: 178.25 -> 179; gear 111: 706.62 -> 707
    assert cfg.max_step_counts == (421, 421, 179, 179, 707, 707)


def test_counter_gap_must_cover_the_silence_tolerance(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r'5 is below board_silent_cycles \+ 1 = 6') as info:
        load_bridge_config(_edited(tmp_path, 'max_counter_gap: 6', 'max_counter_gap: 5'))
    assert info.value.key == 'max_counter_gap'
    cfg = load_bridge_config(_edited(tmp_path, 'board_silent_cycles: 5', 'board_silent_cycles: 2'))
    assert cfg.max_counter_gap == 6 and cfg.board_silent_cycles == 2
    assert cfg.command_timeout_cycles == 5
    assert (cfg.counter_conflict_rejects, cfg.counter_conflict_window_cycles) == (4, 16)


@pytest.mark.parametrize(
    ('text', 'where', 'problem'),
    [
        ('hardware_bridge: [1, 2\n', ':2:1:', "expected ',' or ']', but got '<stream end>'"),
        ('hardware_bridge:\n  ros__parameters:\n    a: 1\n  : : [\n', ':4:3:',
         "expected <block end>, but found ':'"),
        ('hardware_bridge:\n\tros__parameters: {}\n', ':2:1:',
         "found character '\\t' that cannot start any token"),
    ],
)
def test_invalid_yaml_is_one_line_with_file_line_and_column(tmp_path, text, where,
                                                            problem) -> None:
    path = tmp_path / 'x.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_bridge_config(path)
    msg = str(info.value)
    assert '\n' not in msg
    assert msg.startswith(f'{path}{where} invalid YAML: {problem}'), msg
