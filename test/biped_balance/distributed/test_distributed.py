"""Distributed mode: hardware_bridge (+mock) | cop_estimator | balance as three processes.

Real rclpy and Fast DDS on loopback (the session's DDS environment from test/conftest.py is
handed to the subprocesses). Every wait is bounded; no timing is asserted. The measured
sample-to-command latency in cycles is printed (`-s` shows it; docs/ros-launch.md).
"""

from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

from balance_controller.messages import TOPIC_BY_NAME
from balance_controller.model.joints import JOINT_NAMES

pytestmark = pytest.mark.ros

#: Generous bound for three Python processes to import, discover each other and cycle.
UP_TIMEOUT_S = 60.0
#: Bound for a dead controller (no new command, stale) to reach /diagnostics (1 Hz).
FAULT_TIMEOUT_S = 20.0
#: Loop topics of DESIGN §2 checked here (publisher in brackets in the table).
LOOP_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
               'left_foot/cop', 'right_foot/cop', 'joint_commands')
PERIOD_S = 1e-3
#: The bridge's command timeout and the balance node's max input age in these tests (the
#: largest distributed_timeout_s allowed): the launch default (0.05 s) latches a stale-
#: command fault within seconds on a loaded 2-core machine (seen here at load 5-15, where
#: commands arrived up to 0.5 s late), which would leave nothing for the tests to show.
TEST_TIMEOUT_S = '1.0'
#: Namespaces of the shared graph, the latency test's and the death test's.
SHARED_NS, LATENCY_NS, OWN_NS = 'shared', 'latency', 'own'


def _types() -> dict[str, type]:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    by_type = {'sensor_msgs/msg/JointState': JointState,
               'geometry_msgs/msg/WrenchStamped': WrenchStamped,
               'geometry_msgs/msg/PointStamped': PointStamped,
               'std_msgs/msg/Float64MultiArray': Float64MultiArray}
    topics = {name: by_type[TOPIC_BY_NAME[name].msgtype] for name in LOOP_TOPICS}
    topics['/diagnostics'] = DiagnosticArray
    topics['balance/state'] = String
    return topics


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _is_bridge(status, namespace: str) -> bool:
    """A status of this graph's bridge (/diagnostics is global: several graphs share it)."""
    return status.name == f'/{namespace}/hardware_bridge: bridge'



def _value(status, key: str) -> str:
    return next((kv.value for kv in status.values if kv.key == key), '')


def _run_graph(ros_loop, log_dir, namespace: str, **kwargs):
    """A distributed graph in its own namespace (graphs of one session never cross-talk)."""
    g = ros_loop.Graph('distributed', log_dir, env=ros_loop.dds_env(base=dict(os.environ)),
                       distributed_timeout_s=TEST_TIMEOUT_S, namespace=namespace, **kwargs)
    with g:
        yield g
    for p in g.procs:
        err = p.stderr_text()
        assert 'Traceback' not in err, f'{p.name} stderr:\n{err[-3000:]}'


@pytest.fixture(scope='module')
def graph(ros_loop, tmp_path_factory):
    """The distributed mock graph shared by the read-only tests, ended by PID after."""
    yield from _run_graph(ros_loop, tmp_path_factory.mktemp('distributed'), SHARED_NS)


@pytest.fixture
def own_graph(ros_loop, tmp_path):
    """A distributed mock graph of its own (for a test that kills a process)."""
    yield from _run_graph(ros_loop, tmp_path, OWN_NS)


def _wait_loop_closed(graph, observer, commanded: bool = True) -> None:
    """Every loop topic arrives (and, if `commanded`, the balance node commands torque)."""
    def closed() -> bool:
        assert not graph.dead(), f'processes ended: {graph.dead()}'
        # commanded: some command carried torque (HOLD/BALANCE) - a slow loop on a loaded
        # machine may fault later, which the death test tells apart on its own
        return (all(len(observer.messages[t]) >= 50 for t in LOOP_TOPICS)
                and (not commanded or observer.torque_commanded))

    closed_in_time = observer.spin_until(closed, UP_TIMEOUT_S)
    counts = {t: len(observer.messages[t]) for t in LOOP_TOPICS}
    states = [m.data for m in observer.messages['balance/state']]
    diags = [(st.name, st.message) for a in observer.messages['/diagnostics'][-4:]
             for st in a.status]
    logs = {p.name: p.output_text()[-800:] for p in graph.procs}
    assert closed_in_time, (f'loop did not close within {UP_TIMEOUT_S} s: {counts}\n'
                            f'states: {states}\ndiagnostics: {diags}\nlogs: {logs}')


def test_graph_comes_up_across_three_processes_and_closes_the_loop(
        graph, observer_factory) -> None:
    observer = observer_factory(_types(), SHARED_NS)
    _wait_loop_closed(graph, observer)
    names = {(ns, n) for n, ns in observer.node.get_node_names_and_namespaces()}
    assert {(f'/{SHARED_NS}', n) for n in ('hardware_bridge', 'cop_estimator', 'balance')
            } <= names, names
    assert len(graph.pids) == 3  # three processes, none hosting another's node


def test_loop_topics_arrive_with_their_frames_names_and_monotonic_stamps(
        graph, observer_factory) -> None:
    observer = observer_factory(_types(), SHARED_NS)
    _wait_loop_closed(graph, observer, commanded=False)
    for topic in LOOP_TOPICS:
        msgs = observer.messages[topic]
        frame = TOPIC_BY_NAME[topic].frame_id
        if hasattr(msgs[0], 'header'):
            assert {m.header.frame_id for m in msgs} == {frame}, topic
            stamps = [_stamp_s(m) for m in msgs]
            assert np.all(np.diff(stamps) > 0), topic
    for topic in ('joint_states', 'joint_commands'):
        assert {tuple(m.name) for m in observer.messages[topic]} == {tuple(JOINT_NAMES)}
    cells = observer.messages['load_cells'][-1]
    assert len(cells.data) == 8 and all(math.isfinite(f) for f in cells.data)
    # a command carries the stamp of a sample the bridge published (this observer may miss
    # some samples under load: a float stamp matching at all is not a coincidence)
    sample_stamps = {_stamp_s(m) for m in observer.messages['joint_states']}
    cmd_stamps = [_stamp_s(m) for m in observer.messages['joint_commands']]
    assert any(s in sample_stamps for s in cmd_stamps)


def test_sample_to_command_latency_in_cycles_is_measured(
        ros_loop, tmp_path, observer_factory) -> None:
    """In the bridge: each D/A write's age against the stamp of the sample it came from.

    The bridge process runs under bench/ros_loop.py's recorder (as the benchmark does):
    after every cycle that sent torque it keeps now - the command's stamp, the stamp
    being the bus read of the sample (after the in-process mock's boards). In cycles of
    1 ms: how many samples old the torque on the motors is (printed and documented in
    docs/ros-launch.md).
    """
    g = ros_loop.Graph('distributed', tmp_path, env=ros_loop.dds_env(base=dict(os.environ)),
                       recorded=True, distributed_timeout_s=TEST_TIMEOUT_S,
                       namespace=LATENCY_NS)
    with g:
        observer = observer_factory(_types(), LATENCY_NS)
        # the bridge writes D/A frames of fresh commands even if the supervisor has faulted
        # the slow loop to zero torque (seen under load: 'clock: now_s jumped 113 ms')
        _wait_loop_closed(g, observer, commanded=False)
        n = len(observer.messages['joint_commands'])
        observer.spin_until(lambda: len(observer.messages['joint_commands']) >= n + 2000, 20.0)
    stats = json.loads((tmp_path / 'hardware_bridge.json').read_text())
    cycles = np.asarray(stats['s2c_ns'], dtype=float) * 1e-6  # ns -> ms = cycles of 1 ms
    # D/A writes with torque on are counted: a loaded machine may have faulted the slow loop
    # to zero torque for part of the window (604 of 2000 seen at load 1.9 on 2 cores)
    assert cycles.size > 100 and stats['bad_stamps'] == 0
    p50, p99 = np.percentile(cycles, [50, 99])
    print(f'\ndistributed sample-to-command latency (bus read -> D/A write, in the bridge): '
          f'p50 {p50:.2f} cycles, p99 {p99:.2f} cycles, max {cycles.max():.2f} cycles over '
          f'{cycles.size} D/A writes')
    assert np.all(cycles >= 0.0)


def _received(status) -> int:
    return int(_value(status, 'commands_received') or 0)


def test_a_balance_process_that_dies_faults_the_bridge_with_zero_torque(
        own_graph, observer_factory) -> None:
    graph = own_graph
    observer = observer_factory(_types(), OWN_NS)
    # the balance node publishes (a slow loop on a loaded machine may have faulted it to
    # zero torque: the checks below do not rely on torque being on before the kill)
    _wait_loop_closed(graph, observer, commanded=False)
    balance = graph.proc('balance')
    os.kill(balance.popen.pid, signal.SIGKILL)  # no clean shutdown: a crash
    balance.popen.wait(timeout=10)
    n_diag = len(observer.messages['/diagnostics'])

    def new_statuses() -> list:
        return [st for a in observer.messages['/diagnostics'][n_diag:] for st in a.status
                if _is_bridge(st, OWN_NS)]

    def dead_controller_reported() -> bool:
        """Two reports in a row with no new command, torque off, command_stale named."""
        new = new_statuses()
        return len(new) >= 2 and _received(new[-1]) == _received(new[-2]) and all(
            _value(st, 'torque_enabled') == 'False' and 'command_stale' in st.message
            for st in new[-2:])

    reported = observer.spin_until(dead_controller_reported, FAULT_TIMEOUT_S)
    assert reported, [(st.message, _value(st, 'torque_enabled'), _received(st))
                      for st in new_statuses()[-3:]]
    status = new_statuses()[-1]
    assert status.level == b'\x02'  # ERROR (rclpy gives the byte field as bytes)
    # the applied torque the bridge reports is zero from then on
    n_js = len(observer.messages['joint_states'])
    observer.spin_until(lambda: len(observer.messages['joint_states']) >= n_js + 100, 10.0)
    assert len(observer.messages['joint_states']) > n_js
    for m in observer.messages['joint_states'][n_js:]:
        assert all(e == 0.0 for e in m.effort), m.effort
    assert not [d for d in graph.dead() if not d.startswith('balance')]


def _states(observer, since: int = 0) -> list[dict]:
    return [json.loads(m.data) for m in observer.messages['balance/state'][since:]]


def test_an_outside_commander_is_refused_and_the_bridge_fault_reaches_the_balance_state(
        own_graph, observer_factory) -> None:
    """3 N·m from a node that is not the graph's balance node: never applied.

    The bridge refuses every command while the outside publisher is on joint_commands
    (counted, named on /diagnostics), its command goes stale and it latches `command_stale`;
    that latched fault reaches the balance node (hardware_bridge/state), whose supervisor
    goes to FAULT naming it on balance/state: the state does not read `balance` with the
    torque off.
    """
    from sensor_msgs.msg import JointState

    from balance_controller.messages import joint_state, ros_types

    graph = own_graph
    observer = observer_factory(_types(), OWN_NS)
    _wait_loop_closed(graph, observer)
    # the bridge applied the balance node's torque (it is armed: a stale command latches)
    assert observer.spin_until(lambda: any(
        any(e != 0.0 for e in m.effort) for m in observer.messages['joint_states'][-50:]),
        UP_TIMEOUT_S)
    n_js = len(observer.messages['joint_states'])
    n_state = len(observer.messages['balance/state'])
    n_diag = len(observer.messages['/diagnostics'])
    pub = observer.node.create_publisher(JointState, 'joint_commands', 10)
    types = ros_types()
    huge = [3.0] * 6
    import time

    def attack_until(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            pub.publish(joint_state(types, time.monotonic(), JOINT_NAMES, effort=huge))
            if observer.spin_until(predicate, 0.005):
                return True
        return predicate()

    def balance_faulted() -> bool:
        return any(s['state'] == 'fault' for s in _states(observer, n_state))

    assert attack_until(balance_faulted, FAULT_TIMEOUT_S), _states(observer, n_state)
    fault = next(s for s in _states(observer, n_state) if s['state'] == 'fault')
    # the bridge's own latched fault (its command went stale: every command refused), not
    # a silent zero torque under a 'balance' state
    assert 'upstream: fault_latched: command_stale' in fault['reason'], fault

    def blocked_reported() -> bool:
        return any(_is_bridge(st, OWN_NS) and int(_value(st, 'commands_blocked') or 0) > 0
                   and 'distributed_test_observer' in _value(st, 'command_source_block')
                   for a in observer.messages['/diagnostics'][n_diag:] for st in a.status)

    assert attack_until(blocked_reported, FAULT_TIMEOUT_S)
    # the outside torque was never applied: no joint_states with its (clamped) six efforts
    applied = [tuple(m.effort) for m in observer.messages['joint_states'][n_js:]]
    assert applied and not [e for e in applied if min(abs(x) for x in e) >= 1.0], applied[-3:]
    assert 'fault_latched: command_stale' in graph.proc('balance').output_text()
    assert not graph.dead()


def test_the_state_topic_liveliness_is_lost_when_the_balance_process_is_killed(
        own_graph, observer_factory) -> None:
    """balance/state's liveliness (AUTOMATIC, lease 1 s) is lost after a SIGKILL.

    The topic is latched: a late joiner still reads the dead node's last state; its
    liveliness tells a monitor whether that state's publisher is alive.
    """
    from rclpy.duration import Duration
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile
    from std_msgs.msg import String

    graph = own_graph
    observer = observer_factory(_types(), OWN_NS)
    events = []
    # the monitor asks for liveliness with a finite lease (>= the offered 1 s): a reader
    # with the default (infinite) lease is matched but Fast DDS reports no liveliness to it
    observer.node.create_subscription(
        String, 'balance/state', lambda _m: None,
        QoSProfile(depth=20, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                   liveliness=LivelinessPolicy.AUTOMATIC,
                   liveliness_lease_duration=Duration(seconds=2.0)),
        event_callbacks=SubscriptionEventCallbacks(
            liveliness=lambda info: events.append((info.alive_count, info.not_alive_count))))
    _wait_loop_closed(graph, observer, commanded=False)
    assert observer.spin_until(lambda: events and events[-1][0] == 1, 10.0), events
    balance = graph.proc('balance')
    os.kill(balance.popen.pid, signal.SIGKILL)
    balance.popen.wait(timeout=10)
    assert observer.spin_until(lambda: events[-1][0] == 0, FAULT_TIMEOUT_S), events
