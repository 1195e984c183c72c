"""The shipped parameter YAMLs apply to their nodes in any namespace (`ros2 run ... -r __ns:=`).

Real rclpy: the context is initialised with the command line `ros2 run` would hand the
node (`--ros-args -r __ns:=/robot1 --params-file config/<file>`), then the node is made
and its parameters read back.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

CONFIG = Path(__file__).resolve().parents[3] / 'config'
#: The YAMLs handed to rcl as --params-file (the launch files', the executables' defaults).
PARAMS_FILES = ('balance.yaml', 'cop_estimator.yaml', 'balance_suite.yaml')
NAMESPACE = '/robot1'


@pytest.fixture
def namespaced(ros_env) -> Iterator:
    """Make a context initialised with `--ros-args -r __ns:=/robot1 --params-file <file>`."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    contexts = []

    def make(*params_files: Path, namespace: str = NAMESPACE):
        ctx = rclpy.context.Context()
        args = ['node', '--ros-args', '-r', f'__ns:={namespace}']
        for f in params_files:
            args += ['--params-file', str(f)]
        rclpy.init(args=args, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        contexts.append(ctx)
        return ctx

    yield make
    for ctx in contexts:
        if ctx.ok():
            rclpy.shutdown(context=ctx)


def _node_keys(path: Path) -> dict[str, dict]:
    return {k: v['ros__parameters'] for k, v in yaml.safe_load(path.read_text()).items()}


@pytest.mark.parametrize('name', PARAMS_FILES)
def test_every_node_key_of_a_shipped_yaml_matches_the_node_in_any_namespace(name) -> None:
    keys = _node_keys(CONFIG / name)
    assert keys and all(k.startswith('/**/') for k in keys), keys


@pytest.mark.parametrize('name', PARAMS_FILES)
def test_each_section_of_a_shipped_yaml_reaches_its_node_in_a_namespace(namespaced,
                                                                        name) -> None:
    from rclpy.node import Node

    ctx = namespaced(CONFIG / name)
    for key, params in _node_keys(CONFIG / name).items():
        node = Node(key.rsplit('/', 1)[-1], context=ctx,
                    automatically_declare_parameters_from_overrides=True)
        try:
            assert node.get_fully_qualified_name() == f'{NAMESPACE}/{node.get_name()}'
            got = {n: node.get_parameter(n).value for n in params if node.has_parameter(n)}
            assert set(got) == set(params), f'{key}: not applied {set(params) - set(got)}'
            for n, want in params.items():
                value = list(got[n]) if isinstance(want, list) else got[n]
                assert value == want, n
        finally:
            node.destroy_node()


def test_the_balance_node_in_a_namespace_gets_the_robot_model_of_balance_yaml(
        namespaced) -> None:
    from balance_controller.nodes.balance_node import BalanceNode
    from biped_common.model import PlaneParams

    ctx = namespaced(CONFIG / 'balance.yaml', namespace='/robot1/left')
    # without the YAML the node would start on PlaneParams() (4 kg): with the paper's
    # gains that loop is unstable and the node refuses to start
    node = BalanceNode(context=ctx)
    try:
        assert node.get_fully_qualified_name() == '/robot1/left/balance'
        mass = node.get_parameter('sagittal.body_mass_kg').value
        assert mass == 3.62 != PlaneParams().body_mass_kg
        assert node.get_parameter('max_input_age_s').value == 0.02
        assert node.supervisor.config.sagittal_params.body_mass_kg == 3.62
    finally:
        node.destroy_node()


def test_a_plain_node_key_is_ignored_in_a_namespace_which_is_why_they_are_shipped_so(
        namespaced, tmp_path) -> None:
    from rclpy.node import Node

    plain = tmp_path / 'plain.yaml'
    plain.write_text('balance:\n  ros__parameters:\n    hold_duration_s: 7.0\n')
    node = Node('balance', context=namespaced(plain),
                automatically_declare_parameters_from_overrides=True)
    try:
        assert not node.has_parameter('hold_duration_s')  # rcl's rule, checked here
    finally:
        node.destroy_node()
