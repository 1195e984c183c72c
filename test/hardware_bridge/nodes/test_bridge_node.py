"""hardware_bridge node standalone (distributed mode) with the mock in its process (virtual bus)."""

from __future__ import annotations

import time

import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    joint_state,
    read_float64_multi_array,
    read_joint_state,
    read_wrench,
)

#: Deadline of every wait on the graph, s: generous, so that a loaded machine (two copies
#: of these tests beside four CPU hogs on 2 cores) only makes a test slower, never red.
#: No test asserts how fast anything came: what it waits for must happen, and be right.
DEADLINE_S = 60.0


def bridge_node(ros_context, **extra):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.bridge import HardwareBridgeNode

    params = {'mock': True, 'publish_rate_hz': 200.0,
              # a loaded machine delays a topic hop by up to seconds (the test process may
              # not run for that long): a command stale that late is not what these tests are about
              'command_timeout_s': 1.0,  # the most the node takes
              # the test's probe node commands (the launch names the balance node)
              'command_publisher': '/test_probe', **extra}
    return HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])


@pytest.fixture
def bridge(ros_context, ros_probe_class, ros_spinning):
    node = bridge_node(ros_context)
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node], 'single'):
        node.start()
        yield node, probe
        node.stop()


@pytest.fixture
def intruder(ros_context):
    """Another node on the graph (its publishers are not the commanding node's)."""
    from rclpy.node import Node

    node = Node('intruder', context=ros_context)
    yield node
    node.destroy_node()


def commander(probe):
    """(publish(effort) -> None, applied effort of the last joint_states) for the probe."""
    from sensor_msgs.msg import JointState

    pub = probe.node.create_publisher(JointState, 'joint_commands', 10)

    def send(effort) -> None:
        pub.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES, effort=effort))

    def applied() -> tuple[float, ...]:
        """(NaN, ...) before the first joint_states has arrived (nothing applied seen yet)."""
        last = probe.last('joint_states')
        if last is None:
            return (float('nan'),) * len(JOINT_NAMES)
        return read_joint_state(last).effort

    return send, applied


def test_sensor_topics_tare_reset_and_commands_from_the_graph(bridge):
    node, probe = bridge
    assert probe.wait_for(lambda: probe.count('load_cells') >= 10, DEADLINE_S)
    js = read_joint_state(probe.last('joint_states'))
    assert js.name == JOINT_NAMES
    _, frame, force, _ = read_wrench(probe.last('right_foot/wrench'))
    assert frame == 'right_sole' and force[2] > 5.0
    assert read_float64_multi_array(probe.last('load_cells'))[0] == CELL_NAMES
    tare = probe.trigger('/hardware_bridge/tare')
    assert not tare.success and 'total measured force' in tare.message  # standing robot
    reset = probe.trigger('/hardware_bridge/reset')
    assert reset.success
    # the commanding node (named at start): its torque is applied (joint_states effort)
    send, applied = commander(probe)
    effort = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]
    assert probe.wait_for(lambda: send(effort) or applied()[2] > 0.1, DEADLINE_S, poll_s=0.002)
    assert node.guard.refused == 0
    t0 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics('hardware_bridge: bridge', t0), DEADLINE_S)
    diag = probe.diagnostics('hardware_bridge: bridge', t0)[-1]
    assert diag['command_publisher'] == '/test_probe' and diag['command_source_block'] == ''
    assert any(k.startswith('period_p99') for k in diag)


def test_command_publisher_is_refused_at_run_time(bridge):
    node, probe = bridge
    for value in ('/evil', '', '/test_probe'):
        [res] = probe.set_parameters('/hardware_bridge', {'command_publisher': value})
        assert not res.successful
        assert res.reason == 'Trying to set a read-only parameter: command_publisher.'
    assert node.command_publisher == '/test_probe'
    assert node.get_parameter('command_publisher').value == '/test_probe'


def test_an_empty_command_publisher_is_refused_at_start(ros_context):
    with pytest.raises(ValueError, match='command_publisher is empty'):
        bridge_node(ros_context, command_publisher='')


def test_an_outside_publisher_is_refused_counted_and_never_applied(bridge, intruder):
    """3 N·m from another node: refused and counted, the torque never follows it.

    While it publishes, every command is refused (the commanding node's too: the bridge
    cannot tell whose message it took, rclpy gives no publisher per message), the bridge's
    command goes stale and the torque is zero; once it is gone the commander's torque is
    applied again.
    """
    from sensor_msgs.msg import JointState

    node, probe = bridge
    send, applied = commander(probe)
    effort = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]
    assert probe.wait_for(lambda: send(effort) or applied()[2] > 0.1, DEADLINE_S, poll_s=0.002)
    evil = intruder.create_publisher(JointState, 'joint_commands', 10)
    huge = [3.0] * 6
    t0 = time.monotonic()
    sent = 0

    def attack() -> bool:
        nonlocal sent
        evil.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES, effort=huge))
        sent += 1
        send(effort)
        return node.guard.refused >= 200 and sent >= 200

    assert probe.wait_for(attack, DEADLINE_S, poll_s=0.002), (node.guard.refused, sent)
    efforts = [read_joint_state(m).effort for m in probe.since('joint_states', t0)]
    assert efforts and not [e for e in efforts if any(abs(x) > 0.25 for x in e)]
    assert probe.wait_for(lambda: send(effort) or evil.publish(joint_state(
        probe.types, time.monotonic(), JOINT_NAMES, effort=huge)) or applied() == (0.0,) * 6,
        DEADLINE_S, poll_s=0.002)
    assert '/intruder' in node.guard.blocked_reason
    assert node.commands_blocked == node.guard.refused
    t1 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics('hardware_bridge: bridge', t1), DEADLINE_S)
    diag = probe.diagnostics('hardware_bridge: bridge', t1)[-1]
    assert '/intruder' in diag['command_source_block'] and int(diag['commands_blocked']) > 0
    # gone: the commander's torque is used again (after a reset of the stale latch)
    intruder.destroy_publisher(evil)
    assert probe.wait_for(lambda: send(effort) or not node.guard.blocked_reason, DEADLINE_S,
                          poll_s=0.002)
    refused = node.guard.refused

    def resumed() -> bool:
        send(effort)
        if node.latched_fault:  # command_stale, latched while the intruder was on
            probe.trigger('/hardware_bridge/reset')
        return applied()[2] > 0.1

    assert probe.wait_for(resumed, DEADLINE_S, poll_s=0.01)
    assert node.guard.refused == refused


def test_the_commanders_fault_stops_the_torque_latched_with_the_reason(bridge):
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    node, probe = bridge
    send, applied = commander(probe)
    state = probe.node.create_publisher(
        String, 'balance/state', QoSProfile(depth=20, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    effort = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]
    assert probe.trigger('/hardware_bridge/reset').success
    assert probe.wait_for(lambda: send(effort) or applied()[2] > 0.1, DEADLINE_S, poll_s=0.002)
    state.publish(String(data='{"t": 1.0, "state": "fault", "reason": "fall: test"}'))
    # the commander keeps sending torque: none of it is applied
    assert probe.wait_for(lambda: send(effort) or applied() == (0.0,) * 6, DEADLINE_S,
                          poll_s=0.002)
    assert probe.wait_for(lambda: node.latched_fault == (
        'commander_fault: /test_probe reports FAULT (fall: test)'), DEADLINE_S), \
        node.latched_fault
    t0 = time.monotonic()
    for _ in range(50):
        send(effort)
        time.sleep(0.004)
    assert all(read_joint_state(m).effort == (0.0,) * 6 for m in probe.since('joint_states', t0))
    # the bridge says so on its state topic (latched)
    assert probe.wait_for(lambda: node.state_sent == node.latched_fault != '', DEADLINE_S)
    # the commander's reset (INIT) releases it and resets that latch
    state.publish(String(data='{"t": 2.0, "state": "init", "reason": "reset"}'))
    assert probe.wait_for(lambda: send(effort) or applied()[2] > 0.1, DEADLINE_S,
                          poll_s=0.002), (node.latched_fault, node.faults)
    assert node.latched_fault == ''


def rig_outputs(n_cycles: int = 400) -> list:
    """BridgeOutputs of a bridge on the mock: the first cycles (nothing read yet) onwards."""
    import dataclasses

    from biped_balance.lockstep.canbus import open_virtual_bus
    from hardware_bridge.bridge import load_bridge_config
    from hardware_bridge.mock import load_mock_config
    from hardware_bridge.nodes.rig import Rig

    rig = Rig(load_bridge_config(), load_mock_config(),
              open_virtual=lambda channel, fd: open_virtual_bus(channel, fd=fd))
    try:
        t0 = 1234.000_000_000_6  # a stamp that rounds up to the next ns
        rig.bridge.open(t0)
        outs = [rig.bridge.cycle(t0 - 1e-3)]  # before the boards sent anything
        for k in range(n_cycles):
            rig.mock_cycle(t0 + k * 1e-3)
            outs.append(rig.bridge.cycle(t0 + k * 1e-3 + 2e-5))
    finally:
        rig.close()
    last = outs[-1]
    nan = float('nan')
    outs.append(dataclasses.replace(  # untrusted values and a negative stamp (the core
        # stamps every topic of a cycle with its now_s, as the record carries it: once)
        last, stamp_s=-1.5,
        joint_state=dataclasses.replace(last.joint_state, stamp_s=-1.5,
                                        velocity=(nan, -0.0, 1e300, -1e-300, 0.0, 1.0)),
        left_wrench=dataclasses.replace(last.left_wrench, stamp_s=-1.5),
        right_wrench=dataclasses.replace(last.right_wrench, stamp_s=-1.5),
        load_cells=dataclasses.replace(last.load_cells, data=(nan,) * 8)))
    return outs


def fields(msg) -> tuple:
    """Every field of a message, recursively; floats as their 8 bytes (NaN == NaN)."""
    import array
    import struct

    if hasattr(msg, 'get_fields_and_field_types'):
        return tuple((name, fields(getattr(msg, name)))
                     for name in msg.get_fields_and_field_types())
    if isinstance(msg, float):
        return (struct.pack('<d', msg),)
    if isinstance(msg, list | tuple | array.array):
        return tuple(fields(x) for x in msg)
    return (msg,)


def bridge_record(out):
    """The cycle process's record of one cycle's outputs (what the face publishes from)."""
    from biped_balance.loop.bridge import bridge_fields, record_values
    from biped_balance.loop.ipc import RecordLayout

    layout = RecordLayout(bridge_fields(len(JOINT_NAMES), len(CELL_NAMES)))
    rec = layout.empty()
    layout.pack(dict(zip(layout.by_name, record_values(out), strict=True)), rec)
    return rec


def test_the_raw_cdr_published_is_rclpy_serialisation_of_each_topic(ros_context):
    """BridgePublisher's bytes of a cycle record are serialize_message's of each topic.

    The record is the cycle process's (`biped_balance.loop.bridge.record_values` of the bridge's
    outputs), the reference the rclpy message of the outputs themselves. Byte for byte
    except the alignment padding, which Fast CDR leaves uninitialised (seen here: `53 84
    00` after a frame id's NUL) and the encoders write as zeros; and rclpy reads them back
    as the same message, field for field, bit for bit.
    """
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message

    from biped_common.messages import (
        float64_multi_array_from,
        joint_state_from,
        ros_types,
        wrench_stamped_from,
    )
    from hardware_bridge.nodes.bridge_node import BRIDGE_TOPICS, BridgePublisher

    node = rclpy.create_node('cdr_check', context=ros_context)
    try:
        publisher = BridgePublisher(node, JOINT_NAMES, CELL_NAMES)
        types = ros_types()
        outs = rig_outputs()
        assert any(o.sensors_valid for o in outs) and not outs[0].sensors_valid
        for out in outs:
            ref = (joint_state_from(types, out.joint_state),
                   wrench_stamped_from(types, out.left_wrench),
                   wrench_stamped_from(types, out.right_wrench),
                   float64_multi_array_from(types, out.load_cells))
            for topic, data, msg in zip(BRIDGE_TOPICS, publisher.messages(bridge_record(out)),
                                        ref, strict=True):
                theirs = serialize_message(msg)
                assert len(data) == len(theirs), topic
                differ = [i for i, (a, b) in enumerate(zip(data, theirs, strict=True))
                          if a != b]
                # padding: zeros, at most 7 in a row (aligning to 8), never the stamp
                assert all(data[i] == 0 and i >= 12 for i in differ), (topic, differ)
                assert not any(differ[j + 7] == differ[j] + 7 for j in range(len(differ) - 7))
                assert fields(deserialize_message(data, type(msg))) == fields(msg), topic
    finally:
        node.destroy_node()


def test_a_bad_sample_publishes_none_of_its_topics(ros_context):
    """Every topic is encoded before the first is sent: an encoder's error sends nothing."""
    import rclpy

    from hardware_bridge.nodes.bridge_node import BridgePublisher

    node = rclpy.create_node('cdr_bad', context=ros_context)
    try:
        publisher = BridgePublisher(node, JOINT_NAMES, CELL_NAMES)
        sent = []
        publisher.pubs = {name: type('P', (), {'publish': lambda _s, d, n=name: sent.append(n)})()
                          for name in publisher.pubs}
        rec = bridge_record(rig_outputs(3)[-2])
        publisher.publish(rec)
        assert len(sent) == 4

        class Broken:
            def encode(self, *_args):
                raise ValueError('cannot encode')

        cells = publisher.load_cells
        publisher.load_cells = Broken()  # the last topic's encoder
        with pytest.raises(ValueError, match='cannot encode'):
            publisher.publish(rec)
        assert len(sent) == 4
        rec['sample_stamp_s'] = float('nan')  # a stamp no message can carry
        publisher.load_cells = cells
        with pytest.raises(ValueError, match='finite'):
            publisher.publish(rec)
        assert len(sent) == 4
    finally:
        node.destroy_node()
