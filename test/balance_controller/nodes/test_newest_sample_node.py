"""Control-path subscribers (cop_estimator, balance, bridge commands) act on the newest sample.

A burst of samples reaches a node that is not spinning (a node that fell behind); when it
spins again its first answer must be for the newest sample, not the oldest of a queue.
"""

from __future__ import annotations

import time

import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    float64_multi_array,
    joint_state,
    wrench_stamped,
)

#: Samples in a burst (SENSOR_QOS keeps 10: the old queue held all of them).
BURST = 10
#: Deadline of every wait, s: generous (a loaded machine makes a test slower, never red).
DEADLINE_S = 60.0


def _matched(publishers, timeout_s: float = DEADLINE_S) -> bool:
    """Every publisher has matched a subscription (bounded wait)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= 1 for p in publishers):
            return True
        time.sleep(0.01)
    return False


def _spin_until(executor, predicate, timeout_s: float = DEADLINE_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.05)
    return predicate()


class Witness:
    """Readers of the burst's topics, spun on an executor of their own.

    They are in the test's process, so in the same DDS participant as the node under test:
    a sample that reached them has reached that node's reader too (one receive path hands
    it to both). Waiting until they hold the burst's last stamp replaces a fixed sleep.
    """

    def __init__(self, context) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from biped_common.nodes.dds import SENSOR_QOS

        self.node = Node('burst_witness', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.stamps: dict[str, list[float]] = {}
        for topic, cls in (('joint_states', JointState), ('left_foot/wrench', WrenchStamped),
                           ('right_foot/wrench', WrenchStamped),
                           ('joint_commands', JointState)):
            self.stamps[topic] = []
            self.node.create_subscription(cls, topic, lambda m, t=topic: self.stamps[t].append(
                m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), SENSOR_QOS)

    def wait_for_stamp(self, topics, stamp_s: float) -> bool:
        """Spin until each topic delivered `stamp_s` (bounded by DEADLINE_S)."""
        return _spin_until(self.executor, lambda: all(
            any(abs(x - stamp_s) < 1e-9 for x in self.stamps[t]) for t in topics))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def quiet(ros_context):
    """A publisher node and an executor spun by hand only (the node under test waits)."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from biped_common.messages import ros_types

    pub_node = Node('burst_publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    witness = Witness(ros_context)
    made = []

    def add(node):
        made.append(node)
        executor.add_node(node)
        return node

    pub_node.witness = witness
    yield pub_node, ros_types(), executor, add
    executor.shutdown()
    witness.close()
    for n in [*made, pub_node]:
        n.destroy_node()


def _balance_node(context, **kwargs):
    from balance_controller.nodes.balance_node import BalanceNode
    from hardware_bridge.mock import MockHardware

    # the robot's model (the shipped config/balance.yaml holds the same numbers)
    return BalanceNode(context=context, plane_params=MockHardware().physics.plane_params,
                       **kwargs)


def _sensor_publishers(pub_node):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from biped_common.nodes.dds import SENSOR_QOS

    return {'js': pub_node.create_publisher(JointState, 'joint_states', SENSOR_QOS),
            'left': pub_node.create_publisher(WrenchStamped, 'left_foot/wrench', SENSOR_QOS),
            'right': pub_node.create_publisher(WrenchStamped, 'right_foot/wrench', SENSOR_QOS),
            'cells': pub_node.create_publisher(Float64MultiArray, 'load_cells', SENSOR_QOS)}


def _burst(pubs, types, first_s: float, witness: Witness,
           feet_only: bool = False) -> list[float]:
    stamps = [first_s + 0.001 * k for k in range(BURST)]
    for s in stamps:
        if not feet_only:
            pubs['cells'].publish(float64_multi_array(types, CELL_NAMES, [5.0] * 8))
            pubs['js'].publish(joint_state(types, s, JOINT_NAMES, [0.0] * 6, [0.0] * 6,
                                           [0.0] * 6))
        for foot in ('left', 'right'):
            pubs[foot].publish(wrench_stamped(types, s, f'{foot}_sole', (0, 0, 20.0),
                                              (0, 0, 0)))
    topics = ['left_foot/wrench', 'right_foot/wrench'] + ([] if feet_only else ['joint_states'])
    # delivered into the readers' histories (the node under test's too) before it spins
    assert witness.wait_for_stamp(topics, stamps[-1]), {t: witness.stamps[t][-3:]
                                                        for t in topics}
    return stamps


def test_the_control_subscriptions_keep_only_the_newest_sample(ros_context, quiet) -> None:
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy

    from balance_controller.nodes.cop_estimator_node import CopEstimatorNode

    _, _, _, add = quiet
    for node in (add(_balance_node(ros_context)),
                 add(CopEstimatorNode(context=ros_context))):
        assert node.subscriptions, node.get_name()
        for sub in node.subscriptions:
            if sub.topic_name.endswith('/state'):
                continue  # the latched state topics (the bridge's, for the supervisor)
            qos = sub.qos_profile
            assert (qos.history, qos.depth) == (HistoryPolicy.KEEP_LAST, 1), sub.topic_name
            # a BEST_EFFORT reader matches the RELIABLE writers (SENSOR_QOS) and asks no
            # retransmission of a sample already superseded
            assert qos.reliability == ReliabilityPolicy.BEST_EFFORT, sub.topic_name


def test_cop_estimator_answers_a_burst_with_the_newest_pair(ros_context, quiet) -> None:
    from balance_controller.nodes.cop_estimator_node import CopEstimatorNode

    pub_node, types, executor, add = quiet
    node = add(CopEstimatorNode(context=ros_context))
    pubs = _sensor_publishers(pub_node)
    assert _matched([pubs['left'], pubs['right']])
    stamps = _burst(pubs, types, 50.0, pub_node.witness, feet_only=True)
    assert _spin_until(executor, lambda: node.estimates >= 1)
    assert node.last.stamp_s == pytest.approx(stamps[-1], abs=1e-9)


def test_balance_answers_a_burst_with_a_command_for_the_newest_sample(ros_context,
                                                                      quiet) -> None:
    from rclpy.parameter import Parameter

    pub_node, types, executor, add = quiet
    node = add(_balance_node(ros_context, parameter_overrides=[
        Parameter('max_input_age_s', value=5.0), Parameter('max_clock_step_s', value=5.0)]))
    pubs = _sensor_publishers(pub_node)
    assert _matched(list(pubs.values()))
    stamps = _burst(pubs, types, time.monotonic(), pub_node.witness)
    assert _spin_until(executor, lambda: node.updates >= 1)
    assert node.last.stamp_s == pytest.approx(stamps[-1], abs=1e-9)


def test_the_bridge_applies_the_newest_command_of_a_burst(ros_context, quiet) -> None:
    from rclpy.parameter import Parameter
    from rclpy.qos import ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from biped_balance.nodes.bridge import HardwareBridgeNode
    from biped_common.nodes.dds import SENSOR_QOS

    pub_node, types, executor, add = quiet
    node = add(HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True),  # not started: no cycle process
        Parameter('command_publisher', value='/burst_publisher')]))
    # the face only: what it forwards to the cycle process is `last_command`
    (sub,) = [s for s in node.subscriptions if s.topic_name == '/joint_commands']
    assert sub.qos_profile.depth == 1
    assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    pub = pub_node.create_publisher(JointState, 'joint_commands', SENSOR_QOS)
    assert _matched([pub])
    first = time.monotonic()
    for k in range(BURST):
        pub.publish(joint_state(types, first + 0.001 * k, JOINT_NAMES,
                                effort=[0.01 * k] * 6))
    assert pub_node.witness.wait_for_stamp(['joint_commands'], first + 0.001 * (BURST - 1))
    assert _spin_until(executor, lambda: node.commands_received >= 1)
    stamp_s, _names, effort = node.last_command
    assert stamp_s == pytest.approx(first + 0.001 * (BURST - 1), abs=1e-9)
    assert effort == pytest.approx([0.01 * (BURST - 1)] * 6)
