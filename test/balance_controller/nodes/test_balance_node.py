"""balance node standalone: a complete sample in, a command with its stamp out; gains; services."""

from __future__ import annotations

import math

import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    float64_multi_array,
    joint_state,
    read_joint_state,
    read_json_string,
    wrench_stamped,
)

#: Deadline of every wait on the graph, s: generous (a loaded machine makes a test slower,
#: never red; what is waited for must happen, and be right).
DEADLINE_S = 60.0
#: Input age and clock step the node tolerates here, s: a loaded machine (two copies of the
#: tests beside four CPU hogs on 2 cores) delays a topic hop or the node's callback by up to
#: seconds, and a stale-input or late-cycle FAULT is not what these tests are about.
SLACK_S = 5.0


@pytest.fixture
def balance(ros_context, ros_probe_class, ros_spinning):
    from rclpy.parameter import Parameter

    from balance_controller.nodes.balance_node import BalanceNode
    from hardware_bridge.mock import MockHardware

    slack = [Parameter('max_input_age_s', value=SLACK_S),
             Parameter('max_clock_step_s', value=SLACK_S)]
    # the robot's model (the shipped config/balance.yaml holds the same numbers)
    node = BalanceNode(context=ros_context, parameter_overrides=slack,
                       plane_params=MockHardware().physics.plane_params)
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node]):
        yield node, probe


def test_sample_to_command_gains_and_services(balance):
    import time

    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    node, probe = balance
    t = probe.types
    pubs = {'js': probe.node.create_publisher(JointState, 'joint_states', 10),
            'l': probe.node.create_publisher(WrenchStamped, 'left_foot/wrench', 10),
            'r': probe.node.create_publisher(WrenchStamped, 'right_foot/wrench', 10),
            'c': probe.node.create_publisher(Float64MultiArray, 'load_cells', 10)}

    def sample() -> float:
        s = time.monotonic()
        pubs['c'].publish(float64_multi_array(t, CELL_NAMES, [5.0] * 8))
        pubs['js'].publish(joint_state(t, s, JOINT_NAMES, [0.0] * 6, [0.0] * 6, [0.0] * 6))
        for foot, key in (('left', 'l'), ('right', 'r')):
            pubs[key].publish(wrench_stamped(t, s, f'{foot}_sole', (0, 0, 20.0), (0, 0, 0)))
        return s

    stamps = []
    assert probe.wait_for(lambda: stamps.append(sample()) or probe.count('joint_commands') > 20,
                          DEADLINE_S, poll_s=0.002)
    cmd = read_joint_state(probe.last('joint_commands'))
    assert set(cmd.name) == set(JOINT_NAMES) and cmd.stamp_s in {
        round(s * 1e9) / 1e9 for s in stamps} | set(stamps)
    assert node.supervisor.state.value == 'hold'
    [ok] = probe.set_parameters('/balance', {'frontal.kp': 25.0})
    assert ok.successful and node.supervisor.laws['frontal'].kp == 25.0
    [unstable] = probe.set_parameters('/balance', {'sagittal.kf': 500.0})
    assert not unstable.successful and 'unstable' in unstable.reason
    [nan] = probe.set_parameters('/balance', {'sagittal.kd': math.nan})
    assert not nan.successful
    stop = probe.trigger('/balance/stop')
    assert stop.success and node.supervisor.state.value == 'estop'
    assert probe.wait_for(lambda: stamps.append(sample()) or all(
        e == 0.0 for e in read_joint_state(probe.last('joint_commands')).effort), DEADLINE_S)
    assert probe.trigger('/balance/reset').success
    assert probe.wait_for(lambda: stamps.append(sample()) or
                          node.supervisor.state.value == 'hold', DEADLINE_S, poll_s=0.002)
    states = [read_json_string(m)['state'] for m in probe.since('balance/state', 0.0)]
    assert states[:2] == ['init', 'hold'] and 'estop' in states


def test_the_executable_loads_the_shipped_parameters_unless_given_a_file(ros_env):
    from balance_controller.nodes.balance_node import with_default_params_file

    args = with_default_params_file(['balance', '--ros-args', '-p', 'sagittal.kf:=80.0'],
                                    'balance.yaml')
    assert args[:3] == ['balance', '--ros-args', '--params-file']
    assert args[3].endswith('balance.yaml') and args[4:] == ['-p', 'sagittal.kf:=80.0']
    mine = ['balance', '--ros-args', '--params-file', 'mine.yaml']
    assert with_default_params_file(mine, 'balance.yaml') == mine


def test_wrenches_of_different_stamps_are_never_combined(balance):
    """joint_states and the left wrench at t, the right wrench at t + 1 ms: no sample, no update.

    Each of the three stamps must match: a node that compared only two would combine them.
    """
    import time

    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    node, probe = balance
    t = probe.types
    pubs = {'js': probe.node.create_publisher(JointState, 'joint_states', 10),
            'l': probe.node.create_publisher(WrenchStamped, 'left_foot/wrench', 10),
            'r': probe.node.create_publisher(WrenchStamped, 'right_foot/wrench', 10),
            'c': probe.node.create_publisher(Float64MultiArray, 'load_cells', 10)}
    assert probe.wait_for(lambda: all(p.get_subscription_count() for p in pubs.values()),
                          DEADLINE_S)

    def sample(right_offset_s: float) -> float:
        s = time.monotonic()
        pubs['c'].publish(float64_multi_array(t, CELL_NAMES, [5.0] * 8))
        pubs['js'].publish(joint_state(t, s, JOINT_NAMES, [0.0] * 6, [0.0] * 6, [0.0] * 6))
        pubs['l'].publish(wrench_stamped(t, s, 'left_sole', (0, 0, 20.0), (0, 0, 0)))
        pubs['r'].publish(wrench_stamped(t, s + right_offset_s, 'right_sole', (0, 0, 20.0),
                                         (0, 0, 0)))
        time.sleep(0.004)
        return s

    before = node.updates
    mismatched = {sample(0.001) for _ in range(100)}
    # then the same samples with matching stamps: each topic delivers in order, so once the
    # node has combined one of these, every mismatched sample before it has been seen (no
    # fixed wait for the ones in flight)
    matched: set[float] = set()
    assert probe.wait_for(lambda: matched.add(sample(0.0)) or node.updates > before,
                          DEADLINE_S)
    assert probe.wait_for(lambda: probe.count('joint_commands') >= 1, DEADLINE_S)
    # every command is of a matched sample: none was computed from the mismatched ones
    sent = {read_joint_state(m).stamp_s for m in probe.since('joint_commands', 0.0)}
    ns = {round(x * 1e9) / 1e9 for x in matched} | matched
    assert sent and sent <= ns, sorted(sent - ns)[:3]
    assert not sent & ({round(x * 1e9) / 1e9 for x in mismatched} | mismatched)
    assert node.last.stamp_s in ns


def test_balance_margin_is_published_every_margin_decimation_cycles(balance):
    import time

    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from balance_controller.control_law.constrained import MARGIN_LABELS
    from biped_common.messages import read_float64_multi_array

    node, probe = balance
    assert node.margin_decimation == 10
    t = probe.types
    pubs = {'js': probe.node.create_publisher(JointState, 'joint_states', 10),
            'l': probe.node.create_publisher(WrenchStamped, 'left_foot/wrench', 10),
            'r': probe.node.create_publisher(WrenchStamped, 'right_foot/wrench', 10),
            'c': probe.node.create_publisher(Float64MultiArray, 'load_cells', 10)}

    def sample() -> None:
        s = time.monotonic()
        pubs['c'].publish(float64_multi_array(t, CELL_NAMES, [5.0] * 8))
        pubs['js'].publish(joint_state(t, s, JOINT_NAMES, [0.0] * 6, [0.0] * 6, [0.0] * 6))
        for foot, key in (('left', 'l'), ('right', 'r')):
            pubs[key].publish(wrench_stamped(t, s, f'{foot}_sole', (0, 0, 20.0), (0, 0, 0)))

    assert probe.wait_for(lambda: sample() or probe.count('balance/margin') >= 3, DEADLINE_S,
                          poll_s=0.002)
    assert node.supervisor.state.value == 'hold'
    labels, values = read_float64_multi_array(probe.last('balance/margin'))
    assert labels == MARGIN_LABELS
    # the CoP at the centre, no torque: the whole half length and the whole bound, no warning
    assert values[0] == pytest.approx(0.07, abs=1e-3)
    assert values[1] == pytest.approx(values[2]) and values[2] > 1.0
    assert values[3] == 0.0 and values[7] == 0.0
    # decimated: one margin per 10 updates (a margin at updates 0, 10, 20, ...)
    assert probe.count('balance/margin') <= node.updates // 10 + 1


def test_a_bad_control_law_or_margin_is_refused_at_start(ros_context):
    from rclpy.parameter import Parameter

    from balance_controller.nodes.balance_node import BalanceNode
    from hardware_bridge.mock import MockHardware

    params = MockHardware().physics.plane_params
    for name, value, match in (('control_law', 'bogus', 'control_law must be one of paper, '
                                                         'constrained'),
                               ('cop_margin_m', 0.2, 'cop_margin_m must be below'),
                               ('ground_observer', 'yes', 'ground_observer must be one of off, '
                                                          'on'),
                               ('push_observer', 'yes', 'push_observer must be one of off, on')):
        with pytest.raises(ValueError, match=match):
            BalanceNode(context=ros_context, plane_params=params,
                        parameter_overrides=[Parameter(name, value=value)]).destroy_node()
