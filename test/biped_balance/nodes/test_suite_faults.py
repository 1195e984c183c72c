"""Faults through the composed graph: the mock's fault injection -> FAULT, zero torque, reason.

The fault starts at mock time 3.5 s (HOLD 0-2 s, then BALANCE); the bridge detects it
within its bounds (dead cell: 3 samples, silent board: 5 cycles), the supervisor faults on
the upstream fault, the torque is zero and /diagnostics names the reason.
"""

from __future__ import annotations

import dataclasses
import time

import pytest

from biped_common.messages import read_joint_state

FAULT_AT_S = 3.5
CASES = {
    'dead_load_cell': ({'kind': 'dead_cell', 'target': 'left_front_left',
                        'start_s': FAULT_AT_S}, 'load_cell_dead'),
    'silent_encoder_board': ({'kind': 'silent_board', 'target': 'counter',
                              'start_s': FAULT_AT_S}, 'board_silent'),
}


@pytest.fixture
def faulty_suite(ros_context, ros_probe_class, ros_spinning, request):
    from rclpy.parameter import Parameter

    from biped_balance.lockstep.scenarios import builtin_scenario
    from biped_balance.nodes.suite import BalanceSuite

    fault, _ = CASES[request.param]
    spec = dataclasses.replace(builtin_scenario('pilot-slope').runs[0],
                               faults={request.param: fault})
    stall = [Parameter('composed_command_timeout_s', value=0.5)]
    s = BalanceSuite(context=ros_context, run_spec=spec, parameter_overrides=[
        Parameter('publish_rate_hz', value=100.0)], node_overrides={
            'hardware_bridge': stall, 'balance': [Parameter('max_clock_step_s', value=0.5)]})
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [*s.nodes, probe.node]):
        s.start()
        yield s, probe, CASES[request.param][1]
        s.stop()


def fault_reason(s) -> str:
    """The fault reason of the supervisor the cycle process runs (a snapshot of its cores)."""
    snap = s.link.snapshot()
    assert isinstance(snap, dict), snap
    return snap['supervisor']['fault_reason']


@pytest.mark.parametrize('faulty_suite', list(CASES), indirect=True)
def test_fault_gives_fault_zero_torque_and_the_reason_on_diagnostics(faulty_suite):
    s, probe, kind = faulty_suite
    assert probe.wait_for(lambda: s.state == 'balance', 30.0), s.transitions
    assert probe.wait_for(lambda: s.state == 'fault', 30.0), s.transitions
    assert kind in fault_reason(s)
    assert kind in s.transitions[-1][2]  # balance/state's reason, from the cycle's event
    t_fault = time.monotonic()
    time.sleep(0.5)
    applied = [read_joint_state(m).effort for m in probe.since('joint_states', t_fault)]
    assert applied and all(all(e == 0.0 for e in eff) for eff in applied)
    assert probe.wait_for(lambda: probe.diagnostics('/balance: balance', t_fault), 5.0)
    balance = probe.diagnostics('/balance: balance', t_fault)[-1]
    assert balance['state'] == 'fault' and kind in balance['message']
    assert balance['level'] == 2
    bridge = probe.diagnostics('/hardware_bridge: bridge', t_fault)[-1]
    assert kind in bridge['faults'] + bridge['latched_fault']


def suite_cycle(ros_context, clock=None, **params):
    """A suite's parameters, and the cycle its cycle process would run, in this process.

    `clock`: the bus read's stamp (default the process's, time.monotonic); a test that
    steps in simulated time gives its own, so the boards are not caught up to the wall.
    """
    from rclpy.parameter import Parameter

    from biped_balance.loop.process import SuiteCycle
    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    kwargs = dict(s.process_spec.kwargs)
    if clock is not None:
        kwargs['clock'] = clock
    return s, SuiteCycle(**kwargs)


def destroy(s) -> None:
    for n in s.nodes:
        n.destroy_node()


def test_an_exception_in_the_controller_still_ends_in_the_zero_torque_shutdown(ros_context):
    """A controller that raises between receive and transmit stops the cycle cleanly.

    The suite's cycle (built from the suite's spec, as its cycle process does) finishes
    that period at zero torque, and the shutdown the host then runs still delivers the
    bridge's zero frames (no receive is left awaiting its transmit).
    """
    now = [time.monotonic()]   # simulated time, the bus read's stamp too
    s, sc = suite_cycle(ros_context, clock=lambda: now[0], mock=True)
    try:
        t0 = now[0]
        sc.open(t0)
        for k in range(1, 301):
            now[0] = t0 + k * sc.period_s
            sc.step(now[0])

        def broken(*_args):
            raise RuntimeError('controller bug (test)')

        sc.cycle.supervisor.update = broken
        with pytest.raises(RuntimeError, match='controller bug'):
            now[0] = t0 + 301 * sc.period_s
            sc.step(now[0])
        sc.shutdown()
        d = sc.cycle.bridge.diagnostics()
        assert d.shutdown_error == '' and d.shutdown_frames_sent >= (
            sc.rig.config.shutdown_zero_cycles)
    finally:
        sc.cycle.close()
        destroy(s)


def test_a_cycle_stamps_its_sample_at_the_bus_read_after_the_simulated_boards(ros_context):
    """sample_to_command is the PC's latency: the mock's own time is not part of it."""
    s, sc = suite_cycle(ros_context, mock=True)
    try:
        sc.open(time.monotonic())
        mock_cycle = sc.cycle.boards
        handed: list[float] = []

        def slow_boards(now_s: float) -> None:
            handed.append(now_s)
            mock_cycle(now_s)
            time.sleep(0.003)  # the boards take 3 ms (a slow simulation)

        sc.cycle.boards = slow_boards
        for _ in range(3):
            sc.step(time.monotonic())
        # stamped at the read after the boards: their 3 ms are not in sample_to_command
        assert sc.cycle.last.out.stamp_s >= handed[-1] + 0.003
    finally:
        sc.cycle.close()
        destroy(s)


def test_mock_after_write_runs_the_boards_after_the_d_a_write_for_the_next_read(ros_context):
    """Robot order: read what the boards sent before, write, then the boards' next period."""
    s, sc = suite_cycle(ros_context, mock=True, mock_after_write=True)
    try:
        sc.open(time.monotonic())
        order: list[str] = []
        cycle = sc.cycle
        mock_cycle, transmit = cycle.boards, cycle.bridge.transmit

        def boards(now_s: float) -> None:
            order.append('boards')
            mock_cycle(now_s)

        def write():
            order.append('write')
            return transmit()

        cycle.boards, cycle.bridge.transmit = boards, write
        t0 = time.monotonic()
        for k in range(20):
            sc.step(t0 + k * sc.period_s)
        assert order[:4] == ['write', 'boards', 'write', 'boards']
        out = cycle.last.out
        assert out.stamp_s == t0 + 19 * sc.period_s  # stamped at the cycle's start (read)
        # the boards ran one period ahead: this cycle's sample is the previous boards' run
        assert sc.rig.mock_origin_s + sc.rig.mock.time_s == pytest.approx(
            t0 + 20 * sc.period_s, abs=1e-9)
        assert out.sensors_valid, out.faults
    finally:
        sc.cycle.close()
        destroy(s)


@pytest.mark.parametrize(('value', 'busy_wait_us'), [(None, 0.0), (60.0, 60.0)])
def test_busy_wait_parameter_reaches_the_cycle_loop(ros_context, value, busy_wait_us):
    """`busy_wait_us` (read-only) is the cycle process's loop's; the default sleeps all the way."""
    from rclpy.parameter import Parameter

    from biped_balance.loop.process_host import CycleProcess
    from biped_balance.nodes.suite import BalanceSuite

    overrides = [Parameter('mock', value=True)]
    if value is not None:
        overrides.append(Parameter('busy_wait_us', value=value))
    s = BalanceSuite(context=ros_context, parameter_overrides=overrides)
    try:
        assert s.process_spec.busy_wait_us == busy_wait_us
        descriptor = s.describe_parameter('busy_wait_us')
        assert descriptor.read_only and '[µs]' in descriptor.description
        if value is not None:  # what the cycle process's DeadlineLoop says it does
            p = CycleProcess(s.process_spec).start()
            try:
                ready = next(e[1] for e in p.events if e[0] == 'ready')
                assert 'busy-waits the last 60 us' in ready, ready
            finally:
                assert p.stop() == 0
    finally:
        destroy(s)


def test_the_suites_cycle_spec_is_the_one_the_differential_test_builds(ros_context):
    """The suite's parameter path at its defaults = suite_spec of core_defaults (no ROS).

    test/biped_balance/loop/test_differential.py builds the suite's cycle that way without
    rclpy; this ties it to what BalanceSuite really builds.
    """
    from biped_balance.lockstep.scenarios import builtin_scenario
    from biped_balance.loop import core_defaults, load_bridge, suite_spec, supervisor_config_of

    s, sc = suite_cycle(ros_context, mock=True)
    try:
        run = builtin_scenario('pilot-slope').runs[0]
        d = core_defaults(load_bridge(), run)
        params = {'config_file': 'hardware_bridge.yaml', 'interface': '', 'channel': ''}
        assert s.cycle_spec == suite_spec(params, run, supervisor=supervisor_config_of(d),
                                          estimator=d.estimator, command_timeout_s=0.05)
        assert s.process_spec.kwargs['spec'] == s.cycle_spec  # what the cycle process gets
        assert sc.cycle.clock is not None  # real time: the read is stamped by the clock
    finally:
        sc.cycle.close()
        destroy(s)
