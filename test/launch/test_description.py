"""The launch descriptions resolve with the real launch / launch_ros (skipped without them).

launch and launch_ros have no PyPI wheels: these tests run where they are installed (a ROS 2
Jazzy install, or the ros2tools venv built from the jazzy sources, docs/ros-launch.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

pytest.importorskip('launch_ros', reason='launch_ros not installed (no PyPI wheel)')

from launch.actions import LogInfo
from launch.substitutions import LocalSubstitution
from launch.utilities import perform_substitutions
from launch_ros.actions import Node

from launch import LaunchContext


def resolve(module, **launch_args: str) -> tuple[list[Node], list[str]]:
    """Visit a launch description as `ros2 launch` would, without starting processes.

    Returns:
        The Node actions reached (substitutions performed) and the LogInfo messages.
    """
    context = LaunchContext()
    for name, value in launch_args.items():
        context.launch_configurations[name] = value
    nodes: list[Node] = []
    logs: list[str] = []

    def visit(entities) -> None:
        for entity in entities:
            condition = getattr(entity, 'condition', None)
            if condition is not None and not condition.evaluate(context):
                continue
            if isinstance(entity, Node):
                entity._perform_substitutions(context)  # what Node.execute does first
                entity.resolved_cmd = [
                    perform_substitutions(context, part) for part in entity.cmd
                    if not any(isinstance(s, LocalSubstitution) for s in part)]
                nodes.append(entity)
                continue
            if isinstance(entity, LogInfo):
                logs.append(perform_substitutions(context, entity.msg))
            # arguments, opaque functions, groups, namespace and scope actions: as launch does
            visit(entity.visit(context) or [])

    visit(module.generate_launch_description().entities)
    return nodes, logs


def params_given(node: Node) -> dict:
    """The parameters a node's command line hands it (every --params-file merged)."""
    cmd = node.resolved_cmd
    merged: dict = {}
    for i, part in enumerate(cmd):
        if part == '--params-file':
            for key, body in yaml.safe_load(Path(cmd[i + 1]).read_text()).items():
                merged.setdefault(key, {}).update(body['ros__parameters'])
    return merged


@pytest.mark.parametrize(('mode', 'expected'), [
    ('composed', ['balance_suite']),
    ('distributed', ['hardware_bridge', 'cop_estimator', 'balance']),
])
def test_mock_launch_resolves_each_mode(launch_files, ament_prefix, mode, expected) -> None:
    nodes, logs = resolve(launch_files['mock'], mode=mode)
    assert [Path(n.resolved_cmd[0]).name for n in nodes] == expected
    for node in nodes:
        exe = Path(node.resolved_cmd[0])
        assert exe == ament_prefix / 'lib' / 'biped_balance' / exe.name
        assert node.expanded_node_namespace == Node.UNSPECIFIED_NODE_NAMESPACE  # no -r __ns
    assert any(f'mode {mode}' in line for line in logs)


def test_mock_launch_hands_scenario_and_record_to_the_suite(launch_files, ament_prefix) -> None:
    (suite,) = resolve(launch_files['mock'], scenario='pilot-slope', record='true',
                       bag_dir='/tmp/bag')[0]
    params = params_given(suite)
    # no node name is forced on the suite (it hosts several nodes): a wildcard rule
    assert params['/**'] == {'mock': True, 'scenario': 'pilot-slope', 'record_dir': '/tmp/bag'}
    # no package YAML: the mock suite runs on its defaults
    assert '--log-level' in suite.resolved_cmd


@pytest.mark.parametrize('mode', ['composed', 'distributed'])
def test_namespace_is_pushed_on_every_process(launch_files, ament_prefix, mode) -> None:
    nodes, _ = resolve(launch_files['mock'], mode=mode, namespace='left_robot')
    assert nodes
    assert {n.expanded_node_namespace for n in nodes} == {'/left_robot'}
    # the package YAMLs' node keys are handed over so that they match in the namespace
    keys = {k for n in nodes for k in params_given(n)}
    assert keys <= {'/**'} | {k for k in keys if k.startswith('/**/')}, keys
    if mode == 'distributed':
        assert {'/**/balance', '/**/cop_estimator'} <= keys


def test_params_file_is_passed_after_the_defaults(launch_files, ament_prefix, tmp_path) -> None:
    extra = tmp_path / 'gains.yaml'
    extra.write_text('balance:\n  ros__parameters:\n    sagittal_kf: 0.1\n')
    nodes, _ = resolve(launch_files['mock'], mode='distributed', params_file=str(extra))
    for node in nodes:
        files = [node.resolved_cmd[i + 1] for i, p in enumerate(node.resolved_cmd)
                 if p == '--params-file']
        assert files[-1] == str(extra)


def test_a_bad_mode_is_refused_before_anything_starts(launch_files, ament_prefix) -> None:
    with pytest.raises(RuntimeError, match='"mode" provided value "both" is not valid'):
        resolve(launch_files['mock'], mode='both')


@pytest.mark.parametrize(('mode', 'expected'), [
    ('composed', ['balance_suite']),
    ('distributed', ['hardware_bridge', 'cop_estimator', 'balance']),
])
def test_robot_launch_resolves_each_mode(launch_files, ament_prefix, mode, expected) -> None:
    nodes, logs = resolve(launch_files['robot'], mode=mode, channel='vcan0')
    assert [Path(n.resolved_cmd[0]).name for n in nodes] == expected
    bridge_params = params_given(nodes[0])['/**']  # the launch's dict
    if mode == 'composed':  # the robot's model and gains, from the installed share
        files = [nodes[0].resolved_cmd[i + 1] for i, p in enumerate(nodes[0].resolved_cmd)
                 if p == '--params-file']
        share = ament_prefix / 'share' / 'biped_balance' / 'config'
        assert [Path(f) for f in files[:3]] == [share / 'balance_suite.yaml',
                                                share / 'cop_estimator.yaml',
                                                share / 'balance.yaml']
    assert bridge_params['channel'] == 'vcan0'
    assert bridge_params['mock'] is False
    assert any('SocketCAN vcan0' in line for line in logs)
