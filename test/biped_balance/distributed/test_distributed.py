"""Distributed mode: hardware_bridge (+mock) | cop_estimator | balance as three processes.

Real rclpy and Fast DDS on loopback (the session's DDS environment from test/conftest.py is
handed to the subprocesses). Every wait is bounded by a generous deadline; no timing is
asserted (a loaded machine makes a test slower, never red). The measured sample-to-command
latency in cycles is printed (`-s` shows it; docs/ros-launch.md).

Where a test needs the loop to keep commanding torque, a loaded machine may legitimately
stop it: the balance node's cycle late beyond `max_clock_step_s` (or the bridge's beyond its
command timeout) is a FAULT. The test then accepts that fault only (`_late_cycle_fault`):
its reason names the late cycle, never a second sender or anything else, and the torque the
bridge applies goes to zero.
"""

from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

from biped_common.joints import JOINT_NAMES
from biped_common.messages import TOPIC_BY_NAME

pytestmark = pytest.mark.ros

#: Generous bound for three Python processes to import, discover each other and cycle
#: (two copies of the tests beside four CPU hogs on 2 cores: seen up to ~20 s).
UP_TIMEOUT_S = 120.0
#: Bound for a dead controller (no new command, stale) to reach /diagnostics (1 Hz).
FAULT_TIMEOUT_S = 60.0
#: What names a late cycle in a FAULT reason on balance/state: the bridge's `cycle_late`
#: (relayed as `upstream: fault_latched: cycle_late: ...`) and the supervisor's clock-step
#: check (`clock: now_s jumped N ms, K control periods missed: a late cycle or ...`).
LATE_CYCLE_MARKS = ('cycle_late: ', 'control periods missed: a late cycle')
#: Reasons that are never a late cycle, whatever else they say.
NOT_LATE_MARKS = ('counter_conflict', 'foreign_command', 'encoder_jump', 'board_silent')
#: D/A writes with torque on the latency test wants (unless a late cycle faults the loop).
LATENCY_SAMPLES = 100
#: The loop topics of the README's topic table checked here.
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


def _states(observer, since: int = 0) -> list[dict]:
    return [json.loads(m.data) for m in observer.messages['balance/state'][since:]]


def _first_stop(observer, since: int = 0) -> dict | None:
    """The first FAULT / ESTOP on balance/state since message `since` (None: none)."""
    return next((s for s in _states(observer, since) if s['state'] in ('fault', 'estop')),
                None)


def _late_cycle_fault(observer, stop: dict) -> None:
    """Assert that `stop` is a late cycle's FAULT and that the applied torque went to zero.

    The reason names the late cycle and nothing that is not one (never a second sender);
    the bridge's joint_states (the applied torque) then read zero effort, 50 in a row.
    """
    reason = stop.get('reason', '')
    assert stop['state'] == 'fault', stop
    assert any(m in reason for m in LATE_CYCLE_MARKS), f'not a late cycle: {stop}'
    assert not any(m in reason for m in NOT_LATE_MARKS), f'misnamed late cycle: {stop}'

    def torque_zero() -> bool:
        last = observer.messages['joint_states'][-50:]
        return len(last) == 50 and all(e == 0.0 for m in last for e in m.effort)

    n = len(observer.messages['joint_states'])
    assert observer.spin_until(
        lambda: len(observer.messages['joint_states']) >= n + 50 and torque_zero(),
        FAULT_TIMEOUT_S), [tuple(m.effort) for m in observer.messages['joint_states'][-3:]]


def _torque_on(msg) -> bool:
    return any(e != 0.0 for e in msg.effort)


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
    """Every loop topic arrives (and, if `commanded`, the balance node commands torque).

    A late cycle's FAULT before the first torque ends the wait for `commanded` too: that
    fault (and the torque at zero) is asserted instead (`_late_cycle_fault`).
    """
    def closed() -> bool:
        assert not graph.dead(), f'processes ended: {graph.dead()}'
        # commanded: some command carried torque (HOLD/BALANCE) - a slow loop on a loaded
        # machine may fault later, which the death test tells apart on its own
        return (all(len(observer.messages[t]) >= 50 for t in LOOP_TOPICS)
                and (not commanded or observer.torque_commanded
                     or _first_stop(observer) is not None))

    closed_in_time = observer.spin_until(closed, UP_TIMEOUT_S)
    counts = {t: len(observer.messages[t]) for t in LOOP_TOPICS}
    states = [m.data for m in observer.messages['balance/state']]
    diags = [(st.name, st.message) for a in observer.messages['/diagnostics'][-4:]
             for st in a.status]
    logs = {p.name: p.output_text()[-800:] for p in graph.procs}
    assert closed_in_time, (f'loop did not close within {UP_TIMEOUT_S} s: {counts}\n'
                            f'states: {states}\ndiagnostics: {diags}\nlogs: {logs}')
    if commanded and not observer.torque_commanded:
        _late_cycle_fault(observer, _first_stop(observer))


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
        _wait_loop_closed(g, observer, commanded=False)
        # the bridge's joint_states carry the applied torque: each one with torque on
        # follows a D/A write with torque on, which the recorder keeps; a loaded machine
        # may fault the slow loop to zero torque (seen: 'clock: now_s jumped 113 ms'),
        # which ends the measurement
        def enough() -> bool:
            on = sum(1 for m in observer.messages['joint_states'] if _torque_on(m))
            return on >= 2 * LATENCY_SAMPLES or _first_stop(observer) is not None

        assert observer.spin_until(enough, UP_TIMEOUT_S), _states(observer)
        stop = _first_stop(observer)
        if stop is not None:
            _late_cycle_fault(observer, stop)
    stats = json.loads((tmp_path / 'hardware_bridge.json').read_text())
    cycles = np.asarray(stats['s2c_ns'], dtype=float) * 1e-6  # ns -> ms = cycles of 1 ms
    assert stats['bad_stamps'] == 0 and np.all(cycles >= 0.0)
    if stop is None:  # the loop kept commanding: at least as many as the observer saw
        assert cycles.size >= LATENCY_SAMPLES, cycles.size
    if cycles.size:
        p50, p99 = np.percentile(cycles, [50, 99])
        print(f'\ndistributed sample-to-command latency (bus read -> D/A write, in the '
              f'bridge): p50 {p50:.2f} cycles, p99 {p99:.2f} cycles, max {cycles.max():.2f} '
              f'cycles over {cycles.size} D/A writes'
              + (f" (then a late cycle's fault: {stop['reason']})" if stop else ''))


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

    def forwarded(status) -> int:
        """Commands the face handed to the bridge's cycle (received, not refused or lost)."""
        return _received(status) - sum(int(_value(status, k) or 0)
                                       for k in ('commands_blocked', 'commands_dropped'))

    def named(status) -> bool:
        # command_stale: the cycle had a command and it aged; command_missing only when the
        # cycle never got one (on a loaded machine the balance node may die before its
        # first command passed the guard): either way the fault says what happened
        if 'command_stale' in status.message:
            return True
        return 'command_missing' in status.message and forwarded(status) == 0

    def dead_controller_reported() -> bool:
        """Two reports in a row with no new command, torque off, the command fault named."""
        new = new_statuses()
        return len(new) >= 2 and _received(new[-1]) == _received(new[-2]) and all(
            _value(st, 'torque_enabled') == 'False' and named(st) for st in new[-2:])

    reported = observer.spin_until(dead_controller_reported, FAULT_TIMEOUT_S)
    assert reported, [(st.message, _value(st, 'torque_enabled'), _received(st), forwarded(st))
                      for st in new_statuses()[-3:]]
    status = new_statuses()[-1]
    assert status.level == b'\x02'  # ERROR (rclpy gives the byte field as bytes)
    # the applied torque the bridge reports is zero from then on
    n_js = len(observer.messages['joint_states'])
    observer.spin_until(lambda: len(observer.messages['joint_states']) >= n_js + 100,
                        FAULT_TIMEOUT_S)
    assert len(observer.messages['joint_states']) > n_js
    for m in observer.messages['joint_states'][n_js:]:
        assert all(e == 0.0 for e in m.effort), m.effort
    assert not [d for d in graph.dead() if not d.startswith('balance')]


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

    from biped_common.messages import joint_state, ros_types

    graph = own_graph
    observer = observer_factory(_types(), OWN_NS)
    _wait_loop_closed(graph, observer)
    # the bridge applied the balance node's torque (it is armed: a stale command latches),
    # unless a late cycle faulted the loop first (asserted below)
    assert observer.spin_until(lambda: any(
        _torque_on(m) for m in observer.messages['joint_states'][-50:])
        or _first_stop(observer) is not None, UP_TIMEOUT_S)
    n_js = len(observer.messages['joint_states'])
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

    assert attack_until(lambda: _first_stop(observer) is not None, FAULT_TIMEOUT_S), \
        _states(observer)
    fault = _first_stop(observer)
    # the bridge's own latched fault (its command went stale: every command refused), not
    # a silent zero torque under a 'balance' state; or, on a loaded machine, a late cycle
    # that faulted the loop first (that fault only, the torque zero)
    upstream = 'upstream: fault_latched: command_stale' in fault['reason']
    if not upstream:
        _late_cycle_fault(observer, fault)

    def blocked_reported() -> bool:
        return any(_is_bridge(st, OWN_NS) and int(_value(st, 'commands_blocked') or 0) > 0
                   and 'distributed_test_observer' in _value(st, 'command_source_block')
                   for a in observer.messages['/diagnostics'][n_diag:] for st in a.status)

    assert attack_until(blocked_reported, FAULT_TIMEOUT_S)
    # the outside torque was never applied: no joint_states with its (clamped) six efforts
    applied = [tuple(m.effort) for m in observer.messages['joint_states'][n_js:]]
    assert applied and not [e for e in applied if min(abs(x) for x in e) >= 1.0], applied[-3:]
    if upstream:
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
    assert observer.spin_until(lambda: events and events[-1][0] == 1, FAULT_TIMEOUT_S), events
    balance = graph.proc('balance')
    os.kill(balance.popen.pid, signal.SIGKILL)
    balance.popen.wait(timeout=10)
    assert observer.spin_until(lambda: events[-1][0] == 0, FAULT_TIMEOUT_S), events
