"""tune -> parameters YAML -> a real balance_suite loads it -> the lockstep pilot slope settles.

The suite is started the way `balance_suite --ros-args --params-file FILE` starts it: the
file on the context's command line (rcl applies it to the nodes by name), the real
middleware on loopback; its parameters are read back through the balance node's parameter
service, the gains the cycle process runs through run_info (published by the face from the
cycle's own snapshot).
"""

from __future__ import annotations

import json
import math

import pytest

from biped_balance.cli import main
from biped_balance.lab import tune

SERVICE_TIMEOUT_S = 60.0


def _context(args: list[str]):
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.context.Context()
    rclpy.init(args=['balance_suite', '--ros-args', *args], context=ctx,
               signal_handler_options=SignalHandlerOptions.NO)
    return ctx


def test_tune_yaml_loads_unchanged_in_balance_suite_and_settles_the_pilot_slope(
        tmp_path, ros_probe_class, ros_spinning, tolerant_bridge):
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    from biped_balance.nodes.suite import BalanceSuite
    from biped_common.messages import read_json_string

    out = tmp_path / 'tuned.yaml'
    assert main(['tune', '--method', 'poles', '--settling-time', '1.5', '--out',
                 str(out)]) == 0
    written = tune.read_parameters(out)
    assert tune.node_refusal(written) is None
    assert written['sagittal.kp'] != 20.0  # not the shipped defaults: the test could fail
    # the test rig's own file after it (mock robot, a tolerant bridge for a loaded CI)
    rig = tmp_path / 'rig.yaml'
    rig.write_text(
        '/**/balance_suite:\n  ros__parameters:\n    mock: true\n    publish_rate_hz: 100.0\n'
        f'/**/hardware_bridge:\n  ros__parameters:\n    config_file: {tolerant_bridge}\n'
        '    composed_command_timeout_s: 0.5\n'
        '/**/balance:\n  ros__parameters:\n    max_clock_step_s: 0.5\n')
    ctx = _context(['--params-file', str(out), '--params-file', str(rig)])
    try:
        suite = BalanceSuite(context=ctx)
        probe = ros_probe_class(ctx)
        client = AsyncParameterClient(probe.node, '/balance')
        with ros_spinning(ctx, [*suite.nodes, probe.node]):
            suite.start()
            try:
                assert client.wait_for_services(timeout_sec=SERVICE_TIMEOUT_S)
                names = sorted(written)
                future = client.get_parameters(names)
                assert probe.wait_for(future.done, SERVICE_TIMEOUT_S)
                values = [parameter_value_to_python(v) for v in future.result().values]
                assert probe.wait_for(lambda: probe.last('run_info') is not None, 30.0)
                info = read_json_string(probe.last('run_info'))
            finally:
                suite.stop()
    finally:
        if ctx.ok():
            import rclpy

            rclpy.shutdown(context=ctx)
    # every parameter read back exactly as written (types too: a double is a double)
    read_back = dict(zip(names, values, strict=True))
    assert read_back == written
    assert all(type(read_back[k]) is type(written[k]) for k in written)
    # and the cycle process runs these gains (its supervisor's laws, through run_info)
    for plane in ('sagittal', 'frontal'):
        for field in ('kd', 'kp', 'kf', 'pd_m', 'dalpha_rad'):
            assert info['laws'][plane][field] == written[f'{plane}.{field}'], (plane, field)
        assert info['laws'][plane]['law'] == written[f'{plane}.law']
        assert info['model'][plane]['body_inertia_kgm2'] == \
            written[f'{plane}.body_inertia_kgm2']
    # the gains read back, on the lockstep pilot slope: balanced, settled, on the feet
    from balance_controller.control_law import BalanceLaw, LawKind

    laws = {p: BalanceLaw(kind=LawKind(read_back[f'{p}.law']),
                          **{f: read_back[f'{p}.{f}'] for f in ('kd', 'kp', 'kf')})
            for p in ('sagittal', 'frontal')}
    sim = tune.simulate_pilot(laws)
    print(json.dumps(sim))
    assert sim['final_state'] == 'balance' and sim['fault'] is None
    assert sim['settling_time_x_s'] is not None and sim['settling_time_x_s'] < 5.0
    assert sim['peak_cop_x_m'] is not None and 0.0 < abs(sim['peak_cop_x_m']) < 0.06
    assert math.isfinite(sim['max_abs_cop_x_m'])


@pytest.mark.parametrize('gains', [
    {'sagittal.kf': 80.0},                       # accepted
    {'sagittal.kf': 500.0},                      # Routh-Hurwitz unstable
    {'sagittal.kd': 90.0},                       # too fast for the 1 kHz loop
    {'sagittal.kp': 1500.0},                     # outside the declared range
])
def test_tune_refuses_what_ros2_param_set_refuses(gains, ros_context, ros_probe_class,
                                                  ros_spinning):
    """The check of tune (`node_refusal`) and the real balance node agree, gain set by gain set."""
    from balance_controller.nodes.balance_node import BalanceNode

    model = tune.shipped_model()
    node = BalanceNode(context=ros_context, plane_params=model)
    names = tune.parameters_of({p: tune.PAPER_PILOT_LAW for p in ('sagittal', 'frontal')},
                               model)
    before = {name: node.get_parameter(name).value for name in names}
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node]):
        results = probe.set_parameters('/balance', gains)
    accepted = all(r.successful for r in results)
    reason = tune.node_refusal(before | gains)
    assert (reason is None) == accepted, (reason, [r.reason for r in results])
    if not accepted:
        print(reason, '|', results[0].reason)
