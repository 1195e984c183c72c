"""The launch files' process lists as plain data (no launch needed: runs everywhere)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

CONFIG = Path(__file__).resolve().parents[2] / 'config'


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


def _graph(module, **over: str) -> list[dict]:
    return module.graph(_args(module, **over), CONFIG)


def _names(processes: list[dict]) -> list[str]:
    return [p['executable'] for p in processes]


def test_mock_composed_is_one_suite_process_with_the_mock(mock) -> None:
    (suite,) = _graph(mock)
    assert suite['executable'] == 'balance_suite'
    # the robot's real-time settings first (SCHED_FIFO, CPU latency), the mock after: it wins
    assert suite['parameters'] == [CONFIG / 'balance_suite.yaml', {'mock': True}]
    assert suite['ros_arguments'] == ['--log-level', 'info']


def test_mock_distributed_puts_the_mock_in_the_bridge_process(mock) -> None:
    processes = _graph(mock, mode='distributed')
    assert _names(processes) == ['hardware_bridge', 'cop_estimator', 'balance']
    assert processes[0]['parameters'] == [{'mock': True, 'command_timeout_s': 0.05,
                                           'command_publisher': '/balance'}]
    assert processes[1]['parameters'] == [CONFIG / 'cop_estimator.yaml']
    assert processes[2]['parameters'] == [CONFIG / 'balance.yaml', {'max_input_age_s': 0.05}]


def test_a_scenario_in_distributed_mode_is_refused_not_ignored(mock) -> None:
    with pytest.raises(ValueError, match='scenario:=pilot-slope needs mode:=composed'):
        _graph(mock, mode='distributed', scenario='pilot-slope')


@pytest.mark.parametrize('which', ['mock', 'robot'])
def test_distributed_timeout_reaches_the_bridge_and_the_balance_node(launch_files, which):
    processes = _graph(launch_files[which], mode='distributed', distributed_timeout_s='0.02')
    assert processes[0]['parameters'][0]['command_timeout_s'] == 0.02
    assert processes[2]['parameters'][-1] == {'max_input_age_s': 0.02}


@pytest.mark.parametrize('value', ['0', '-1', 'fast', 'nan', '2'])
def test_a_bad_distributed_timeout_is_refused(mock, value) -> None:
    with pytest.raises(ValueError, match='distributed_timeout_s'):
        _graph(mock, mode='distributed', distributed_timeout_s=value)


def test_mock_record_scenario_and_bag_dir_reach_the_suite(mock) -> None:
    (suite,) = _graph(mock, record='true', scenario='pilot-slope', bag_dir='/tmp/b')
    assert suite['parameters'][-1] == {'mock': True, 'scenario': 'pilot-slope',
                                       'record_dir': '/tmp/b'}


@pytest.mark.parametrize('which', ['mock', 'robot'])
def test_record_without_bag_dir_records_in_the_cwd(launch_files, which, tmp_path,
                                                   monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (suite,) = _graph(launch_files[which], record='true')
    assert suite['parameters'][-1]['record_dir'] == str(tmp_path)


def test_a_relative_bag_dir_is_made_absolute(mock, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (suite,) = _graph(mock, record='true', bag_dir='runs/a')
    assert suite['parameters'][-1]['record_dir'] == str(tmp_path / 'runs' / 'a')


def test_no_bag_is_asked_without_record(mock) -> None:
    (suite,) = _graph(mock, bag_dir='/tmp/b')
    assert 'record_dir' not in suite['parameters'][-1]


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_params_file_comes_last_in_every_process(launch_files, which, mode) -> None:
    processes = _graph(launch_files[which], mode=mode, params_file='/x/gains.yaml')
    assert processes
    assert all(p['parameters'][-1] == Path('/x/gains.yaml') for p in processes)


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_every_package_yaml_handed_over_exists(launch_files, which, mode) -> None:
    for p in _graph(launch_files[which], mode=mode):
        for f in p['parameters']:
            if isinstance(f, Path):
                assert f.is_file(), f
                assert all('ros__parameters' in v for v in yaml.safe_load(f.read_text()).values())


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize(('name', 'value'), [('mode', 'compose'), ('record', 'yes'),
                                             ('log_level', 'loud')])
def test_a_value_outside_its_choices_is_refused_by_name(launch_files, which, name, value):
    with pytest.raises(ValueError, match=f"{name}:='{value}' is not one of"):
        _graph(launch_files[which], **{name: value})


def test_robot_composed_runs_the_suite_on_socketcan_with_the_channel(robot) -> None:
    (suite,) = _graph(robot, channel='can1')
    assert suite['executable'] == 'balance_suite'
    assert suite['parameters'][:3] == [CONFIG / 'balance_suite.yaml',
                                       CONFIG / 'cop_estimator.yaml', CONFIG / 'balance.yaml']
    assert suite['parameters'][3] == {'mock': False, 'interface': 'socketcan',
                                      'channel': 'can1'}


def test_robot_distributed_has_no_mock(robot) -> None:
    processes = _graph(robot, mode='distributed')
    assert _names(processes) == ['hardware_bridge', 'cop_estimator', 'balance']
    assert processes[0]['parameters'][0]['mock'] is False


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize(('namespace', 'name'), [('', '/balance'), ('robot', '/robot/balance'),
                                                 ('/a/b/', '/a/b/balance')])
def test_the_bridge_takes_commands_from_the_graphs_balance_node_only(launch_files, which,
                                                                      namespace, name):
    processes = _graph(launch_files[which], mode='distributed', namespace=namespace)
    assert processes[0]['executable'] == 'hardware_bridge'
    assert next(p for p in processes[0]['parameters'] if isinstance(p, dict))[
        'command_publisher'] == name


def test_robot_refuses_an_empty_channel(robot) -> None:
    with pytest.raises(ValueError, match='channel'):
        _graph(robot, channel=' ')


def test_any_namespace_rekeys_plain_node_names(mock, tmp_path) -> None:
    src = tmp_path / 'p.yaml'
    src.write_text('balance:\n  ros__parameters:\n    a: 1\n'
                   '/robot/cop_estimator:\n  ros__parameters:\n    b: 2\n')
    out = yaml.safe_load(mock.any_namespace(src, tmp_path).read_text())
    assert out == {'/**/balance': {'ros__parameters': {'a': 1}},
                   '/robot/cop_estimator': {'ros__parameters': {'b': 2}}}


def test_any_namespace_refuses_a_yaml_that_is_not_a_mapping(mock, tmp_path) -> None:
    src = tmp_path / 'p.yaml'
    src.write_text('- a\n- b\n')
    with pytest.raises(ValueError, match='maps node names'):
        mock.any_namespace(src, tmp_path)


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_every_executable_launched_is_installed(launch_files, installed_scripts, which, mode):
    for name in _names(_graph(launch_files[which], mode=mode)):
        assert name in installed_scripts, f'{name} is launched but setup.py does not install it'


@pytest.mark.parametrize('which', ['mock', 'robot'])
@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_every_package_yaml_applies_in_any_namespace_as_shipped(launch_files, which, mode):
    for p in _graph(launch_files[which], mode=mode):
        for f in p['parameters']:
            if isinstance(f, Path):
                assert all(k.startswith('/**/') for k in yaml.safe_load(f.read_text())), f


def test_a_namespace_rekeys_only_the_users_params_file(mock, tmp_path) -> None:
    user = tmp_path / 'gains.yaml'
    user.write_text('balance:\n  ros__parameters:\n    sagittal.kf: 80.0\n')
    args = _args(mock, mode='distributed', namespace='left', params_file=str(user))
    procs = mock.namespaced(mock.graph(args, CONFIG), args, tmp_path)
    copies = {p['parameters'][-1] for p in procs}
    (copy,) = copies  # one copy for every process
    assert copy != user and yaml.safe_load(copy.read_text()) == {
        '/**/balance': {'ros__parameters': {'sagittal.kf': 80.0}}}
    shipped = [f for p in procs for f in p['parameters'][:-1] if isinstance(f, Path)]
    assert shipped and all(f.parent == CONFIG for f in shipped)  # handed over as they are


@pytest.mark.parametrize(('namespace', 'params_file'), [('', '/x/gains.yaml'), ('left', '')])
def test_no_copy_without_a_namespace_or_a_params_file(mock, tmp_path, namespace, params_file):
    args = _args(mock, mode='distributed', namespace=namespace, params_file=params_file)
    procs = mock.graph(args, CONFIG)
    assert mock.namespaced(procs, args, tmp_path) == procs
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize('mode', ['composed', 'distributed'])
@pytest.mark.parametrize('namespace', ['', 'left'])
def test_a_tune_file_reaches_the_balance_node_unchanged(mock, tmp_path, mode, namespace):
    """`biped-balance tune --out` is a params_file as it is, with or without a namespace."""
    from biped_balance.lab import tune

    model = tune.shipped_model()
    laws = {p: tune.design_plane(p, model[p], method='lqr').law for p in ('sagittal', 'frontal')}
    user = tmp_path / 'tuned.yaml'
    tune.write_parameters(user, tune.parameters_yaml(tune.parameters_of(laws, model), 'test'))
    args = _args(mock, mode=mode, namespace=namespace, params_file=str(user))
    procs = mock.namespaced(mock.graph(args, CONFIG), args, tmp_path)
    runs_balance = [p for p in procs if p['executable'] in ('balance_suite', 'balance')]
    assert runs_balance
    for p in runs_balance:
        last = p['parameters'][-1]  # the user's file comes last: its values win
        assert yaml.safe_load(Path(last).read_text()) == yaml.safe_load(user.read_text())
