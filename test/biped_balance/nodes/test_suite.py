"""balance_suite in-process with the mock on a virtual bus: topics, balance, parameters, services.

One suite runs for the whole module on the pilot-slope scenario (the slope flattens at 6 s).
Tests run in file order: what they change (gains, the e-stop) comes last. The cycle runs
in the suite's cycle process: what the tests know of the cores comes through the face
(the newest record's state, the transitions, a snapshot of the cores).
"""

from __future__ import annotations

import itertools
import math
import os
import time
from pathlib import Path

import pytest

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    TOPIC_BY_NAME,
    read_float64_multi_array,
    read_joint_state,
    read_json_string,
    read_point,
    read_wrench,
    time_s,
)

REPO = Path(__file__).resolve().parents[3]
#: Topics at a reduced rate here (a loaded 2-core CI machine); the default is 1000 Hz.
PUBLISH_RATE_HZ = 250.0
#: A stall of the cycle thread longer than the bridge's composed command timeout (default
#: 0.05 s) or the supervisor's max_clock_step_s (0.1 s) is a fault; a CI machine shared
#: with other jobs stalls threads for 100+ ms (seen here at load 8 on 2 cores), the robot
#: PC does not: the tests allow this much.
TEST_STALL_S = 0.5
FLATTEN_S = 11.0  # pilot-slope: flattened from 10 s within 1 s


def laws(s):
    """The gains of the supervisor the cycle process runs (a snapshot of its cores)."""
    snap = s.link.snapshot()
    assert isinstance(snap, dict), snap
    return snap['supervisor']['laws']


#: starts tried for a suite whose robot reaches BALANCE (`started_balancing`)
STARTS = 3


def started_balancing(s, probe) -> bool:
    """Wait for BALANCE (True); False if the supervisor faulted first, zero torque since.

    A cycle process starved before BALANCE (a loaded machine: no CPU for it for hundreds
    of ms while the mock robot, in real time, goes on) lets the robot fall: that start
    must show the fault and zero applied torque after it (judged here); the caller may
    start again.
    """
    assert probe.wait_for(lambda: s.state in ('balance', 'fault'), 60.0), s.transitions
    if s.state == 'balance':
        return True
    t_fault = time.monotonic()
    time.sleep(0.5)
    applied = [read_joint_state(m).effort for m in probe.since('joint_states', t_fault + 0.05)]
    assert applied and all(e == 0.0 for eff in applied for e in eff), 'torque after a fault'
    return False


@pytest.fixture(scope='module')
def suite(module_ros_context, ros_probe_class, ros_spinning):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    for _ in range(STARTS):
        s = BalanceSuite(context=module_ros_context, parameter_overrides=[
            Parameter('mock', value=True), Parameter('scenario', value='pilot-slope'),
            Parameter('publish_rate_hz', value=PUBLISH_RATE_HZ)], node_overrides={
                'hardware_bridge': [Parameter('composed_command_timeout_s',
                                              value=TEST_STALL_S)],
                'balance': [Parameter('max_clock_step_s', value=TEST_STALL_S)]})
        probe = ros_probe_class(module_ros_context)
        with ros_spinning(module_ros_context, [*s.nodes, probe.node]):
            s.start()
            s.t_start = time.monotonic()
            if started_balancing(s, probe):
                yield s, probe
                s.stop()
                return
            s.stop()
    pytest.fail(f'the mock robot fell before BALANCE in {STARTS} starts: {s.transitions}')


def test_every_topic_arrives_with_its_type_frame_names_and_monotonic_stamps(suite):
    _, probe = suite
    names = [t.name for t in TOPIC_BY_NAME.values() if t.rate_hz != 1.0]
    assert probe.wait_for(lambda: all(probe.count(n) >= 20 for n in names
                                      if n not in ('balance/state', 'run_info')), 30.0), (
        {n: probe.count(n) for n in names})
    assert probe.wait_for(lambda: probe.count('/diagnostics') >= 1, 10.0)
    assert probe.count('run_info') == 1 and probe.count('balance/state') >= 2
    for name, spec in TOPIC_BY_NAME.items():
        msgs = probe.since(name, 0.0)
        cls = getattr(probe.types, spec.msgtype.rsplit('/', 1)[1])
        assert all(isinstance(m, cls) for m in msgs), name
        if hasattr(msgs[0], 'header') and name != '/diagnostics':
            assert {m.header.frame_id for m in msgs} == {spec.frame_id}, name
            stamps = [time_s(m.header.stamp) for m in msgs]
            assert all(b > a for a, b in itertools.pairwise(stamps)), name
            assert abs(stamps[-1] - time.monotonic()) < 5.0, f'{name}: monotonic clock'
    js = read_joint_state(probe.last('joint_states'))
    assert js.name == JOINT_NAMES and len(js.position) == len(js.velocity) == len(js.effort) == 6
    cmd = read_joint_state(probe.last('joint_commands'))
    assert set(cmd.name) == set(JOINT_NAMES) and len(cmd.effort) == 6 and not cmd.position
    labels, data = read_float64_multi_array(probe.last('load_cells'))
    assert labels == CELL_NAMES and len(data) == 8
    _, frame, force, _ = read_wrench(probe.last('left_foot/wrench'))
    assert frame == 'left_sole' and force[2] > 5.0
    info = read_json_string(probe.last('run_info'))
    assert info['scenario_run'] == 'pilot-slope' and info['mode'] == 'composed'
    states = [read_json_string(m)['state'] for m in probe.since('balance/state', 0.0)]
    assert states[:2] == ['init', 'hold']


def test_the_mock_balances_on_the_pilot_slope_and_the_cop_comes_back(suite):
    s, probe = suite
    # HOLD 2 s, BALANCE on the slope, the slope flattens at 6 s (0.5 s ramp), then law (20)
    # brings the CoP back over the sole centre. Generous bounds, no timing asserted: the
    # cycle runs in real time, and on a loaded machine its late cycles (the boards held
    # the last command) shake the robot; how near the centre it settles is the lockstep
    # tests' (test/biped_balance/lockstep/, 5 mm), here it must stand, the CoP well inside
    # the sole (+-70 mm) and back towards its centre.
    assert probe.wait_for(lambda: time.monotonic() - s.t_start > FLATTEN_S + 6.0, 60.0)
    assert s.state == 'balance', s.transitions
    t_end = probe.since('cop', 0.0)
    recent = [read_point(m)[2][0] for m in t_end[-int(PUBLISH_RATE_HZ):]]  # the last ~1 s
    assert all(math.isfinite(x) for x in recent)
    assert max(abs(x) for x in recent) < 0.05, f'CoP x in the last second: {recent[-5:]}'
    assert abs(sum(recent) / len(recent)) < 0.015, f'CoP x in the last second: {recent[-5:]}'
    truth = [read_point(m)[2][0] for m in probe.since('mock/truth/cop', 0.0)[-50:]]
    assert max(abs(x) for x in truth) < 0.05
    ground = probe.last('mock/truth/ground').vector
    assert ground.y == pytest.approx(0.0, abs=1e-9), 'the slope was flattened'


def test_diagnostics_report_the_cycle_the_bridge_and_the_supervisor(suite):
    _, probe = suite
    t0 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics(': balance', t0), 5.0)
    cycle = probe.diagnostics('balance_suite: cycle', t0)[-1]
    for key in ('period_mean_us', 'period_p99_us', 'period_max_us', 'overruns',
                'sample_to_command_p99_us', 'face_records_lost', 'scheduling', 'cycle_pid'):
        assert key in cycle, key
    assert float(cycle['period_mean_us']) > 0.0  # a figure, not asserted (bench/ has them)
    balance = probe.diagnostics('/balance: balance', t0)[-1]
    assert balance['state'] == 'balance'
    bridge = probe.diagnostics('/hardware_bridge: bridge', t0)[-1]
    assert bridge['torque_enabled'] == 'True' and bridge['faults'] == ''


def test_joint_states_carry_the_torque_commanded_from_the_same_sample(suite):
    """The D/A write of a sample's command is in the sample's own cycle (receive/transmit).

    joint_states (stamp t) reports the torque the bridge sent in cycle t; joint_commands
    (stamp t) the command computed from sample t: equal to within one D/A code.
    """
    s, probe = suite
    t0 = time.monotonic()
    assert probe.wait_for(lambda: len(probe.since('joint_commands', t0)) >= 100, 10.0)
    sent = {time_s(m.header.stamp): read_joint_state(m).effort
            for m in probe.since('joint_states', t0)}
    code_nm = [d.torque_per_code_nm for d in s.bridge_config.dacs]
    limit_nm = [d.torque_limit_nm for d in s.bridge_config.dacs]
    pairs = 0
    for m in probe.since('joint_commands', t0):
        applied = sent.get(time_s(m.header.stamp))
        cmd = read_joint_state(m)
        if applied is None or not any(applied):
            continue
        assert tuple(cmd.name) == tuple(s.joint_names)
        for j, e in enumerate(cmd.effort):
            if abs(e) < limit_nm[j]:  # (beyond the limit the bridge saturates)
                assert abs(applied[j] - e) <= code_nm[j], (j, applied[j], e)
        pairs += 1
    assert pairs >= 50, pairs



def test_joint_states_go_out_at_the_publish_rate_in_every_second(suite):
    """joint_states at `publish_rate_hz` (decimated from the 1 kHz records) in every second.

    Counted per 1 s window: what the face published (never more than the rate: all the
    records would be 1000 a second; at least a quarter of it, a generous bound for a loaded
    machine, not a speed figure) and what a subscriber got (never more than published).
    A Python subscriber's own limit is the machine's (a few hundred messages a second on
    this loaded VM, whatever the publisher's rate): it is not the face's rate.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    s, probe = suite
    arrivals: list[float] = []
    sub = probe.node.create_subscription(
        JointState, '/joint_states', lambda _m: arrivals.append(time.monotonic()),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    windows = 4
    published = []
    rate = 50.0  # well below what the face can publish on a loaded machine (all: 1000/s)
    [ok] = probe.set_parameters('/balance_suite', {'publish_rate_hz': rate})
    assert ok.successful, ok.reason
    try:
        time.sleep(0.5)
        assert probe.wait_for(lambda: len(arrivals) >= 10, 10.0)
        t0 = time.monotonic()
        for i in range(windows + 1):
            time.sleep(max(0.0, t0 + i - time.monotonic()))
            published.append(s.records_published)
        time.sleep(0.5)  # the last window's messages in flight
    finally:
        probe.node.destroy_subscription(sub)
        [ok] = probe.set_parameters('/balance_suite', {'publish_rate_hz': PUBLISH_RATE_HZ})
        assert ok.successful, ok.reason
    sent = [b - a for a, b in itertools.pairwise(published)]
    got = [sum(1 for a in arrivals if t0 + i <= a < t0 + i + 1) for i in range(windows)]
    assert all(0.25 * rate <= n <= 1.2 * rate for n in sent), (sent, rate)
    assert sum(got) <= sum(sent) + 0.2 * rate, (got, sent)


def test_the_cycle_runs_in_a_process_of_its_own_that_never_imported_rclpy(suite):
    s, probe = suite
    pid = s.cycle_pid
    assert pid and pid != os.getpid() and s.process.alive
    assert s.hello['pid'] == pid and s.hello['rclpy_imported'] is False  # at its start
    snap = s.link.snapshot()
    assert snap['pid'] == pid and snap['rclpy_modules'] == []  # now, while it runs
    maps = Path(f'/proc/{pid}/maps').read_text()
    assert 'rclpy' not in maps and 'librcl' not in maps and 'fastrtps' not in maps.lower()
    own = Path(f'/proc/{os.getpid()}/maps').read_text()
    assert 'rclpy' in own  # the face has it (the check above could fail)
    t0 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics('balance_suite: cycle', t0), 5.0)
    assert int(probe.diagnostics('balance_suite: cycle', t0)[-1]['cycle_pid']) == pid


def test_parameters_valid_gain_applies_bad_ones_are_refused_with_the_reason(suite):
    s, probe = suite
    [ok] = probe.set_parameters('/balance', {'sagittal.kf': 80.0})
    assert ok.successful, ok.reason
    assert laws(s)['sagittal'].kf == 80.0  # in the core the cycle process runs
    [nan] = probe.set_parameters('/balance', {'sagittal.kf': math.nan})
    assert not nan.successful and 'nan' in nan.reason  # rclpy's range check comes first
    [out_of_range] = probe.set_parameters('/balance', {'sagittal.kp': -1.0})
    assert not out_of_range.successful and out_of_range.reason
    [unstable] = probe.set_parameters('/balance', {'sagittal.kf': 500.0})
    assert not unstable.successful and 'unstable' in unstable.reason
    # the reason is the cycle's supervisor's own (the same text as a core of that config)
    from balance_controller.supervisor import BalanceSupervisor

    twin = BalanceSupervisor(s.cycle_spec.supervisor, s.joint_names)
    assert twin.set_gains('sagittal', kf=80.0) is None
    assert unstable.reason == twin.set_gains('sagittal', kf=500.0)
    now = laws(s)
    assert now['sagittal'].kf == 80.0 and now['sagittal'].kp == 20.0
    [ro] = probe.set_parameters('/balance', {'hold_duration_s': 1.0})
    assert not ro.successful  # read-only
    time.sleep(0.3)
    assert s.state in ('hold', 'balance')  # no fault from the changes (HOLD if run alone)


def test_an_outside_joint_commands_publisher_moves_nothing(suite):
    from sensor_msgs.msg import JointState

    from biped_common.messages import joint_state

    s, probe = suite
    # the suite's own 1 kHz commands are not fed back through its executor: no
    # subscription until another publisher is on the graph
    assert s._commands_subscription is None and s.outside_commands == 0
    pub = probe.node.create_publisher(JointState, 'joint_commands', 10)
    before = s.outside_commands
    t0 = time.monotonic()
    huge = [2.0] * 6
    while time.monotonic() - t0 < 1.0:
        pub.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES, effort=huge))
        time.sleep(0.005)
    assert probe.wait_for(lambda: s.outside_commands - before >= 50, 5.0), s.outside_commands
    applied = [read_joint_state(m).effort for m in probe.since('joint_states', t0)]
    assert applied and all(list(e) != huge for e in applied)
    assert s.state == 'balance'
    probe.node.destroy_publisher(pub)
    t1 = time.monotonic()
    assert probe.wait_for(lambda: probe.diagnostics('balance_suite: cycle', t1), 5.0)
    assert int(probe.diagnostics('balance_suite: cycle', t1)[-1][
        'outside_joint_commands_ignored']) >= 50


def test_the_outside_count_is_exactly_what_the_outside_publisher_sent(suite):
    """The guard counts the outside messages only: N sent, at most N counted, none after.

    The suite's own 1 kHz joint_commands reach the same subscription: counting them too
    would make the count run far past N and go on after the outside publisher stopped.
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from biped_common.messages import joint_state

    s, probe = suite
    pub = probe.node.create_publisher(
        JointState, 'joint_commands',
        QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    assert probe.wait_for(lambda: s._commands_subscription is not None
                          and pub.get_subscription_count() > 0, 10.0)
    time.sleep(0.3)  # the subscription matched the publisher
    before = s.outside_commands
    n = 100
    for i in range(n):
        # stamps no suite message carries (the suite's are its samples' monotonic stamps)
        pub.publish(joint_state(probe.types, 1.0 + i * 1e-3, JOINT_NAMES, effort=[0.0] * 6))
        time.sleep(0.002)
    # the subscription keeps the last 10 (SENSOR_QOS): a face starved by a loaded machine
    # may lose some of a burst; never more than were sent (the suite's own do not count)
    assert probe.wait_for(lambda: s.outside_commands - before >= n // 2, 10.0), (
        s.outside_commands - before)
    time.sleep(0.5)  # the suite keeps publishing its own commands meanwhile
    counted = s.outside_commands - before
    assert n // 2 <= counted <= n, counted
    probe.node.destroy_publisher(pub)
    time.sleep(0.5)
    assert s.outside_commands - before == counted  # none once it stopped
    assert s.state in ('hold', 'balance')  # the outside commands changed nothing


def test_the_shipped_bridge_file_and_no_fault_in_the_whole_run(suite):
    """The suite runs the shipped bridge file; however late its cycles came, nothing faulted.

    A loaded machine delays cycles: those are counted as late cycles (warnings, their
    frames lost or caught up), never a counter reject of a second sender. Behaviour only:
    how many cycles came late depends on the machine and is not judged.
    """
    import yaml

    s, _ = suite
    shipped = yaml.safe_load((REPO / 'config' / 'hardware_bridge.yaml').read_text())
    shipped = shipped['hardware_bridge']['ros__parameters']
    cfg = s.bridge_config
    assert cfg.counter_conflict_rejects == shipped['counter_conflict_rejects'] == 4
    assert cfg.counter_conflict_window_cycles == shipped['counter_conflict_window_cycles']
    assert cfg.max_counter_gap == shipped['max_counter_gap']
    snap = s.link.snapshot()
    assert isinstance(snap, dict), snap
    d = snap['bridge']
    assert d.latched_fault == '' and snap['supervisor']['fault_reason'] == '', d.fault_cycles
    assert 'counter_conflict' not in d.fault_cycles, d.fault_cycles
    # a lone reject is a warning (the frame dropped), not a second sender; at load 20-26
    # one reject per message was seen once in ~2,700 cycles (1,900 of them late)
    assert all(n < cfg.counter_conflict_rejects for n in d.counter_rejects.values()), (
        d.counter_rejects, d.late_cycles, d.late_max_missed_periods)
    assert not {'fault', 'estop'} & {state for _, state, _ in s.transitions}, s.transitions


def test_services_tare_refused_while_standing_start_refused_once_started(suite):
    _, probe = suite
    tare = probe.trigger('/hardware_bridge/tare')
    assert not tare.success and 'tare refused' in tare.message
    start = probe.trigger('/balance/start')
    assert not start.success and 'already started' in start.message


def test_stop_gives_zero_torque_at_once_latched_then_reset_restarts(suite):
    s, probe = suite
    stop = probe.trigger('/balance/stop')
    assert stop.success, stop.message
    t0 = time.monotonic()
    assert probe.wait_for(lambda: s.state == 'estop', 5.0), s.transitions[-3:]
    time.sleep(0.5)
    for m in probe.since('joint_commands', t0):
        assert all(e == 0.0 for e in read_joint_state(m).effort)
    applied = [read_joint_state(m).effort for m in probe.since('joint_states', t0 + 0.05)]
    assert applied and all(all(e == 0.0 for e in eff) for eff in applied)
    assert s.state == 'estop', 'latched'
    assert not probe.trigger('/balance/start').success
    states = [read_json_string(m) for m in probe.since('balance/state', t0 - 1.0)]
    assert states[-1]['state'] == 'estop' and 'stop' in states[-1]['reason']
    reset = probe.trigger('/balance/reset')
    assert reset.success, reset.message
    assert probe.wait_for(lambda: s.state == 'hold', 10.0), s.transitions[-3:]
    assert probe.wait_for(lambda: any(e != 0.0 for e in read_joint_state(
        probe.last('joint_states')).effort), 5.0), 'torque back after the reset'


def test_the_state_topic_offers_liveliness_as_in_distributed_mode(suite):
    """balance/state is latched and alive (AUTOMATIC liveliness, a 1 s lease).

    So a monitor can tell a state whose publisher died from a standing one.
    """
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy

    _, probe = suite
    topic = '/balance/state'
    assert probe.wait_for(lambda: probe.node.get_publishers_info_by_topic(topic), 10.0)
    [info] = probe.node.get_publishers_info_by_topic(topic)
    qos = info.qos_profile
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.liveliness == LivelinessPolicy.AUTOMATIC
    assert qos.liveliness_lease_duration.nanoseconds == 1_000_000_000
