"""Faults through the composed graph: the mock's fault injection -> FAULT, zero torque, reason.

The fault starts at mock time 3.5 s (HOLD 0-2 s, then BALANCE); the bridge detects it
within its bounds (dead cell: 3 samples, silent board: 5 cycles), the supervisor faults on
the upstream fault, the torque is zero and /diagnostics names the reason.
"""

from __future__ import annotations

import dataclasses
import time

import pytest

from balance_controller.messages import read_joint_state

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


@pytest.mark.parametrize('faulty_suite', list(CASES), indirect=True)
def test_fault_gives_fault_zero_torque_and_the_reason_on_diagnostics(faulty_suite):
    s, probe, kind = faulty_suite
    assert probe.wait_for(lambda: s.supervisor.state.value == 'balance', 30.0), (
        s.supervisor.transitions)
    assert probe.wait_for(lambda: s.supervisor.state.value == 'fault', 30.0), (
        s.supervisor.transitions)
    assert kind in s.supervisor.fault_reason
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


def test_an_exception_in_the_controller_still_ends_in_the_zero_torque_shutdown(
        ros_context, ros_spinning):
    """A controller that raises between receive and transmit stops the cycle cleanly.

    The cycle finishes at zero torque, and the bridge's shutdown cycles still deliver
    their zero frames (no receive is left awaiting its transmit).
    """
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('publish_rate_hz', value=100.0)],
        node_overrides={'hardware_bridge': [
            Parameter('composed_command_timeout_s', value=0.5)]})
    with ros_spinning(ros_context, s.nodes):
        s.start()
        time.sleep(0.3)

        def broken(*_args):
            raise RuntimeError('controller bug (test)')

        s.supervisor.update = broken
        deadline = time.monotonic() + 10.0
        while s.loop.error is None and time.monotonic() < deadline:
            time.sleep(0.01)
        s.stop()
    assert isinstance(s.loop.error, RuntimeError) and s.loop.after_error is None
    d = s.bridge.diagnostics()
    assert d.shutdown_error == '' and d.shutdown_frames_sent >= (
        s.rig.config.shutdown_zero_cycles)


def test_a_cycle_stamps_its_sample_at_the_bus_read_after_the_simulated_boards(ros_context):
    """sample_to_command is the PC's latency: the mock's own time is not part of it."""
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[Parameter('mock', value=True)])
    try:
        s.bridge.open(time.monotonic())
        mock_cycle = s.cycle.boards
        handed: list[float] = []

        def slow_boards(now_s: float) -> None:
            handed.append(now_s)
            mock_cycle(now_s)
            time.sleep(0.003)  # the boards take 3 ms (a slow simulation)

        s.cycle.boards = slow_boards
        for _ in range(3):
            s._cycle(time.monotonic())
        # stamped at the read after the boards: their 3 ms are not in sample_to_command
        assert s._out.stamp_s >= handed[-1] + 0.003
    finally:
        s.rig.close()
        for n in s.nodes:
            n.destroy_node()


def test_mock_after_write_runs_the_boards_after_the_d_a_write_for_the_next_read(ros_context):
    """Robot order: read what the boards sent before, write, then the boards' next period."""
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('mock_after_write', value=True)])
    try:
        s.bridge.open(time.monotonic())
        order: list[str] = []
        mock_cycle, transmit = s.cycle.boards, s.bridge.transmit

        def boards(now_s: float) -> None:
            order.append('boards')
            mock_cycle(now_s)

        def write():
            order.append('write')
            return transmit()

        s.cycle.boards, s.bridge.transmit = boards, write
        t0 = time.monotonic()
        for k in range(20):
            s._cycle(t0 + k * s.period_s)
        assert order[:4] == ['write', 'boards', 'write', 'boards']
        assert s._out.stamp_s == t0 + 19 * s.period_s  # stamped at the cycle's start (read)
        # the boards ran one period ahead: this cycle's sample is the previous boards' run
        assert s.rig.mock_origin_s + s.rig.mock.time_s == pytest.approx(
            t0 + 20 * s.period_s, abs=1e-9)
        assert s._out.sensors_valid, s._out.faults
    finally:
        s.rig.close()
        for n in s.nodes:
            n.destroy_node()


@pytest.mark.parametrize(('value', 'busy_wait_ns'), [(None, 0), (60.0, 60_000)])
def test_busy_wait_parameter_reaches_the_cycle_loop(ros_context, value, busy_wait_ns):
    """`busy_wait_us` (read-only) is the cycle loop's; the default sleeps all the way."""
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite

    overrides = [Parameter('mock', value=True)]
    if value is not None:
        overrides.append(Parameter('busy_wait_us', value=value))
    s = BalanceSuite(context=ros_context, parameter_overrides=overrides)
    try:
        assert s.loop.busy_wait_ns == busy_wait_ns
        descriptor = s.describe_parameter('busy_wait_us')
        assert descriptor.read_only and '[µs]' in descriptor.description
    finally:
        s.rig.close()
        for n in s.nodes:
            n.destroy_node()


def test_the_suites_cycle_spec_is_the_one_the_differential_test_builds(ros_context):
    """The suite's parameter path at its defaults = suite_spec of core_defaults (no ROS).

    test/biped_balance/loop/test_differential.py builds the suite's cycle that way without
    rclpy; this ties it to what BalanceSuite really builds.
    """
    from rclpy.parameter import Parameter

    from biped_balance.lockstep.scenarios import builtin_scenario
    from biped_balance.loop import core_defaults, load_bridge, suite_spec, supervisor_config_of
    from biped_balance.nodes.suite import BalanceSuite

    s = BalanceSuite(context=ros_context, parameter_overrides=[Parameter('mock', value=True)])
    try:
        run = builtin_scenario('pilot-slope').runs[0]
        d = core_defaults(load_bridge(), run)
        params = {'config_file': 'hardware_bridge.yaml', 'interface': '', 'channel': ''}
        assert s.cycle_spec == suite_spec(params, run, supervisor=supervisor_config_of(d),
                                          estimator=d.estimator, command_timeout_s=0.05)
        assert s.cycle.clock is not None  # real time: the read is stamped by the clock
    finally:
        s.cycle.close()
        for n in s.nodes:
            n.destroy_node()
