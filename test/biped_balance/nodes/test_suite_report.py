"""A balance_suite bag (stamps: time.monotonic()) reported on the run's own time axis."""

from __future__ import annotations

import time


def test_a_suite_bag_is_reported_from_the_run_start(ros_context, ros_spinning, tmp_path):
    from rclpy.parameter import Parameter

    from biped_balance.nodes.suite import BalanceSuite
    from biped_balance.report.metrics import MetricOptions, run_metrics
    from biped_balance.report.series import load_series

    s = BalanceSuite(context=ros_context, parameter_overrides=[
        Parameter('mock', value=True), Parameter('publish_rate_hz', value=100.0),
        Parameter('record_dir', value=str(tmp_path))], node_overrides={
            'hardware_bridge': [Parameter('composed_command_timeout_s', value=0.5)],
            'balance': [Parameter('max_clock_step_s', value=0.5)]})
    with ros_spinning(ros_context, s.nodes):
        s.start()
        try:
            time.sleep(3.0)  # HOLD (2 s), then BALANCE
        finally:
            s.stop()
    [bag] = list(tmp_path.iterdir())
    run = load_series(bag)
    # the bag's stamps are the machine's monotonic time; the report's start at 0
    assert run.time_origin_s > 0.0
    assert run.joint_t_s[0] == 0.0 and run.cop_t_s[0] >= 0.0
    assert run.duration_s() < 60.0
    m = run_metrics(run, MetricOptions())
    hold = next(t for t, state, _ in run.states if state == 'hold')
    assert -0.1 < hold < 1.0                 # HOLD from the first samples on
    # HOLD's 2 s on the supervisor's clock: the first cycle at or after them switches (a
    # loaded machine's late cycle switches late, within the tests' stall allowance)
    assert hold + 2.0 - 1e-6 <= m['control_switch_s'] <= hold + 2.0 + 0.5, m['control_switch_s']
    assert m['control_switch_s'] < run.duration_s() + 0.5
