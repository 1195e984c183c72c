"""The launch files' process lists as plain data (no launch needed: runs everywhere)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest


@pytest.fixture
def mock(launch_files):
    return launch_files['mock']


@pytest.fixture
def robot(launch_files):
    return launch_files['robot']


def _args(module, **over: str) -> dict[str, str]:
    args = {name: default for name, (default, _, _) in module.ARGUMENTS.items()}
    args.update(over)
    return args


def _names(processes: list[dict]) -> list[str]:
    return [p['executable'] for p in processes]


def test_mock_composed_is_one_suite_process_with_the_mock(mock) -> None:
    (suite,) = mock.graph(_args(mock))
    assert suite['executable'] == 'balance_suite'
    assert suite['parameters'] == [{'mock': True}]
    assert suite['ros_arguments'] == ['--log-level', 'info']


def test_mock_distributed_puts_the_mock_in_the_bridge_process(mock) -> None:
    processes = mock.graph(_args(mock, mode='distributed', scenario='pilot-slope'))
    assert _names(processes) == ['hardware_bridge', 'cop_estimator', 'balance']
    assert processes[0]['parameters'] == [{'mock': True, 'scenario': 'pilot-slope'}]
    assert processes[1]['parameters'] == processes[2]['parameters'] == []


def test_mock_record_scenario_and_bag_dir_reach_the_suite(mock) -> None:
    (suite,) = mock.graph(_args(mock, record='true', scenario='pilot-slope', bag_dir='/tmp/b'))
    assert suite['parameters'] == [
        {'mock': True, 'scenario': 'pilot-slope', 'record_dir': '/tmp/b'}]


@pytest.mark.parametrize('which', ['mock', 'robot'])
def test_record_without_bag_dir_names_a_dated_bag_in_the_cwd(launch_files, which, tmp_path,
                                                             monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    module = launch_files[which]
    (suite,) = module.graph(_args(module, record='true'))
    bag = Path(suite['parameters'][0]['record_dir'])
    assert bag.parent == tmp_path
    assert re.fullmatch(r'biped_balance_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d', bag.name)


def test_a_relative_bag_dir_is_made_absolute(mock, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (suite,) = mock.graph(_args(mock, record='true', bag_dir='runs/a'))
    assert suite['parameters'][0]['record_dir'] == str(tmp_path / 'runs' / 'a')


def test_no_bag_is_asked_without_record(mock) -> None:
    (suite,) = mock.graph(_args(mock, bag_dir='/tmp/b'))
    assert 'record_dir' not in suite['parameters'][0]


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_params_file_comes_last_in_every_process(launch_files, which, mode):
    module = launch_files[which]
    processes = module.graph(_args(module, mode=mode, params_file='/x/gains.yaml'))
    assert processes
    assert all(p['parameters'][-1] == '/x/gains.yaml' for p in processes)


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize(('name', 'value'), [('mode', 'compose'), ('record', 'yes'),
                                             ('log_level', 'loud')])
def test_a_value_outside_its_choices_is_refused_by_name(launch_files, which, name, value):
    module = launch_files[which]
    with pytest.raises(ValueError, match=f"{name}:='{value}' is not one of"):
        module.graph(_args(module, **{name: value}))


def test_robot_composed_runs_the_suite_on_socketcan_with_the_channel(robot) -> None:
    (suite,) = robot.graph(_args(robot, channel='can1'))
    assert suite['executable'] == 'balance_suite'
    params = suite['parameters'][0]
    assert params['mock'] is False
    assert (params['interface'], params['channel']) == ('socketcan', 'can1')


def test_robot_distributed_has_no_mock(robot) -> None:
    processes = robot.graph(_args(robot, mode='distributed'))
    assert _names(processes) == ['hardware_bridge', 'cop_estimator', 'balance']
    assert processes[0]['parameters'][0]['mock'] is False


def test_robot_refuses_an_empty_channel(robot) -> None:
    with pytest.raises(ValueError, match='channel'):
        robot.graph(_args(robot, channel=' '))


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_every_executable_launched_is_installed(launch_files, installed_scripts, which, mode):
    module = launch_files[which]
    for name in _names(module.graph(_args(module, mode=mode))):
        assert name in installed_scripts, f'{name} is launched but setup.py does not install it'
