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
#: Bound for a fault to reach /diagnostics (1 Hz) after the balance process dies.
FAULT_TIMEOUT_S = 15.0
#: Loop topics of DESIGN §2 checked here (publisher in brackets in the table).
LOOP_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
               'left_foot/cop', 'right_foot/cop', 'joint_commands')
PERIOD_S = 1e-3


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


def _bridge_statuses(observer) -> list:
    return [s for a in observer.messages['/diagnostics'] for s in a.status
            if s.name.endswith(': bridge')]


def _value(status, key: str) -> str:
    return next((kv.value for kv in status.values if kv.key == key), '')


def _run_graph(ros_loop, log_dir):
    g = ros_loop.Graph('distributed', log_dir, env=ros_loop.dds_env(base=dict(os.environ)))
    with g:
        yield g
    for p in g.procs:
        err = p.stderr_text()
        assert 'Traceback' not in err, f'{p.name} stderr:\n{err[-3000:]}'


@pytest.fixture(scope='module')
def graph(ros_loop, tmp_path_factory):
    """The distributed mock graph shared by the read-only tests, ended by PID after."""
    yield from _run_graph(ros_loop, tmp_path_factory.mktemp('distributed'))


@pytest.fixture
def own_graph(ros_loop, tmp_path):
    """A distributed mock graph of its own (for a test that kills a process)."""
    yield from _run_graph(ros_loop, tmp_path)


def _wait_loop_closed(graph, observer) -> None:
    """Every loop topic arrives and the balance node commands torque (bounded)."""
    def closed() -> bool:
        assert not graph.dead(), f'processes ended: {graph.dead()}'
        return (all(len(observer.messages[t]) >= 50 for t in LOOP_TOPICS)
                and any(any(e != 0.0 for e in m.effort)
                        for m in observer.messages['joint_commands'][-20:]))

    missing = observer.spin_until(closed, UP_TIMEOUT_S)
    counts = {t: len(observer.messages[t]) for t in LOOP_TOPICS}
    logs = {p.name: p.output_text()[-1500:] for p in graph.procs}
    assert missing, f'loop did not close within {UP_TIMEOUT_S} s: {counts}\nlogs: {logs}'


def test_graph_comes_up_across_three_processes_and_closes_the_loop(
        graph, observer_factory) -> None:
    observer = observer_factory(_types())
    _wait_loop_closed(graph, observer)
    names = observer.node_names()
    assert {'hardware_bridge', 'cop_estimator', 'balance'} <= names, names
    assert len(graph.pids) == 3  # three processes, none hosting another's node


def test_loop_topics_arrive_with_their_frames_names_and_monotonic_stamps(
        graph, observer_factory) -> None:
    observer = observer_factory(_types())
    _wait_loop_closed(graph, observer)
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
    # a command carries the stamp of a sample the bridge published
    sample_stamps = {_stamp_s(m) for m in observer.messages['joint_states']}
    cmd_stamps = [_stamp_s(m) for m in observer.messages['joint_commands'][-200:]]
    assert sum(s in sample_stamps for s in cmd_stamps) > len(cmd_stamps) // 2


def test_sample_to_command_latency_in_cycles_is_measured(graph, observer_factory) -> None:
    """Across the processes: the newest sample when a command arrives vs the command's stamp.

    Both arrive here after one DDS hop, as they reach the bridge: the difference, in 1 ms
    cycles, is how many samples old the command the bridge applies is (printed, documented
    in docs/ros-launch.md; not asserted beyond being a count of cycles >= 0).
    """
    observer = observer_factory(_types())
    newest = {'t': -math.inf}
    lags: list[float] = []

    def hook(topic: str, msg) -> None:
        if topic == 'joint_states':
            newest['t'] = max(newest['t'], _stamp_s(msg))
        elif topic == 'joint_commands' and math.isfinite(newest['t']):
            lags.append((newest['t'] - _stamp_s(msg)) / PERIOD_S)

    observer.hooks.append(hook)
    _wait_loop_closed(graph, observer)
    start = len(lags)
    observer.spin_until(lambda: len(lags) >= start + 2000, 20.0)
    a = np.asarray(lags[start:])
    assert a.size > 100
    p50, p99 = np.percentile(a, [50, 99])
    print(f'\ndistributed sample-to-command latency: p50 {p50:.1f} cycles, p99 {p99:.1f} '
          f'cycles, max {a.max():.1f} cycles over {a.size} commands')
    assert np.all(a > -1.0)  # never a command from a sample not yet taken


def test_a_balance_process_that_dies_faults_the_bridge_with_zero_torque(
        own_graph, observer_factory) -> None:
    graph = own_graph
    observer = observer_factory(_types())
    _wait_loop_closed(graph, observer)
    states = [json.loads(m.data)['state'] for m in observer.messages['balance/state']]
    assert states and states[-1] in ('hold', 'balance'), states
    n_diag = len(observer.messages['/diagnostics'])
    balance = graph.proc('balance')
    os.kill(balance.popen.pid, signal.SIGKILL)  # no clean shutdown: a crash
    balance.popen.wait(timeout=10)

    def faulted() -> bool:
        new = [s for a in observer.messages['/diagnostics'][n_diag:] for s in a.status
               if s.name.endswith(': bridge')]
        return any(_value(s, 'torque_enabled') == 'False' and 'command_' in s.message
                   for s in new)

    assert observer.spin_until(faulted, FAULT_TIMEOUT_S), [
        (s.message, _value(s, 'torque_enabled')) for s in _bridge_statuses(observer)[-3:]]
    status = _bridge_statuses(observer)[-1]
    assert status.level == 2  # ERROR
    assert 'command_stale' in status.message or 'command_missing' in status.message
    # the applied torque the bridge reports is zero from then on
    n_js = len(observer.messages['joint_states'])
    observer.spin_until(lambda: len(observer.messages['joint_states']) >= n_js + 100, 10.0)
    for m in observer.messages['joint_states'][n_js:]:
        assert all(e == 0.0 for e in m.effort), m.effort
    assert not [d for d in graph.dead() if not d.startswith('balance')]
