"""hardware_bridge node standalone (distributed mode) with the mock in its process (virtual bus)."""

from __future__ import annotations

import time

import pytest

from balance_controller.messages import (
    joint_state,
    read_float64_multi_array,
    read_joint_state,
    read_wrench,
)
from balance_controller.model.joints import CELL_NAMES, JOINT_NAMES


@pytest.fixture
def bridge(ros_context, ros_probe_class, ros_spinning):
    from rclpy.parameter import Parameter

    from hardware_bridge.nodes.bridge_node import HardwareBridgeNode

    node = HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('publish_rate_hz', value=200.0),
        # a CI machine shared with other jobs delays a topic hop by tens of ms
        Parameter('command_timeout_s', value=0.5)])
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node], 'single'):
        node.start()
        yield node, probe
        node.stop()


def test_sensor_topics_tare_reset_and_commands_from_the_graph(bridge):
    from sensor_msgs.msg import JointState

    node, probe = bridge
    assert probe.wait_for(lambda: probe.count('load_cells') >= 10, 20.0)
    js = read_joint_state(probe.last('joint_states'))
    assert js.name == JOINT_NAMES
    _, frame, force, _ = read_wrench(probe.last('right_foot/wrench'))
    assert frame == 'right_sole' and force[2] > 5.0
    assert read_float64_multi_array(probe.last('load_cells'))[0] == CELL_NAMES
    tare = probe.trigger('/hardware_bridge/tare')
    assert not tare.success and 'total measured force' in tare.message  # standing robot
    reset = probe.trigger('/hardware_bridge/reset')
    assert reset.success
    # a commander on the graph: its torque is applied (joint_states effort)
    pub = probe.node.create_publisher(JointState, 'joint_commands', 10)
    effort = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]

    def applied() -> bool:
        pub.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES, effort=effort))
        return read_joint_state(probe.last('joint_states')).effort[2] > 0.1

    assert probe.wait_for(applied, 10.0, poll_s=0.002)
    # only the configured commander: another publisher on the topic blocks every command
    [ok] = probe.set_parameters('/hardware_bridge', {'command_publisher': '/balance'})
    assert ok.successful
    assert probe.wait_for(lambda: (pub.publish(joint_state(
        probe.types, time.monotonic(), JOINT_NAMES, effort=effort)) or
        node.commands_blocked > 20), 10.0, poll_s=0.002)
    assert 'test_probe' in node._blocked_reason
    t0 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics('hardware_bridge: bridge', t0), 5.0)
    diag = probe.diagnostics('hardware_bridge: bridge', t0)[-1]
    assert 'test_probe' in diag['command_source_block']
    assert any(k.startswith('period_p99') for k in diag)
