"""The lockstep runner: determinism, the two message paths, faults, e-stop, bag rates."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_balance.lockstep.columns import COL
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.recording import bag_summary, iter_mcap_messages

PILOT = builtin_scenario('pilot-slope').runs[0]
SHORT = replace(PILOT, duration_s=1.5, hold_duration_s=0.5)


def test_two_runs_identical() -> None:
    a = LockstepRunner(SHORT, stage_timing=False).run()
    b = LockstepRunner(SHORT, stage_timing=False).run()
    np.testing.assert_array_equal(a.series, b.series)
    assert a.transitions == b.transitions
    other = LockstepRunner(replace(SHORT, seed=1), stage_timing=False).run()
    assert not np.array_equal(a.series[:, COL['cop_x_m']], other.series[:, COL['cop_x_m']])


def test_fast_cdr_bag_equals_the_builders_bag(tmp_path) -> None:
    """The fast encoders write the very bytes the lead's builders + serialize_cdr write."""
    spec = replace(SHORT, duration_s=0.6)
    fast = LockstepRunner(spec, tmp_path / 'fast', stage_timing=False).run()
    slow = LockstepRunner(spec, tmp_path / 'slow', fast_cdr=False, stage_timing=False).run()
    np.testing.assert_array_equal(fast.series, slow.series)
    a = [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(tmp_path / 'fast'
                                                                      / 'fast.mcap')]
    b = [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(tmp_path / 'slow'
                                                                      / 'slow.mcap')]
    assert len(a) > 600 * 12
    assert a == b


def test_rates_configurable(tmp_path) -> None:
    spec = replace(SHORT, duration_s=1.0, rates_hz={'joint_states': 100.0, 'load_cells': 0.0,
                                                    'mock/truth/push': 10.0})
    LockstepRunner(spec, tmp_path / 'bag').run()
    topics = bag_summary(tmp_path / 'bag')['topics']
    assert topics['/joint_states'][1] == 100
    assert topics['/mock/truth/push'][1] == 10
    assert topics['/cop'][1] == 1000
    assert '/load_cells' not in topics


FAULT_AT = 1.0  # in BALANCE (hold 0.5 s)


@pytest.mark.parametrize(('name', 'fault', 'kind', 'bound'), [
    ('dead load cell', {'kind': 'dead_cell', 'target': 'left_rear_left'}, 'load_cell_dead',
     'dead_cycles'),
    ('silent encoder board', {'kind': 'silent_board', 'target': 'counter'}, 'board_silent',
     'board_silent_cycles'),
    ('D/A board silent (its acknowledgement frames stop)',
     {'kind': 'silent_board', 'target': 'dac'}, 'board_silent', 'board_silent_cycles'),
    ('silent A/D board', {'kind': 'silent_board', 'target': 'adc'}, 'board_silent',
     'board_silent_cycles'),
])
def test_fault_zero_torque_within_the_bound(name, fault, kind, bound) -> None:
    spec = replace(SHORT, duration_s=1.2, faults={'f': {**fault, 'start_s': FAULT_AT}})
    runner = LockstepRunner(spec, stage_timing=False)
    result = runner.run()
    k0 = round(FAULT_AT * 1000)
    enabled = result.column('torque_enabled')
    state = result.column('state')
    assert enabled[k0 - 1] == 1.0 and state[k0 - 1] == 2
    k_zero = k0 + int(np.argmax(enabled[k0:] == 0.0))
    k_fault = k0 + int(np.argmax(state[k0:] == 3))
    limit = getattr(runner.bridge_config, bound) if bound == 'board_silent_cycles' else \
        runner.bridge_config.load_cells.dead_cycles
    print(f'{name}: bridge zero torque {k_zero - k0} cycles, supervisor FAULT '
          f'{k_fault - k0} cycles after the onset (bound {bound} = {limit})')
    assert k_zero - k0 <= limit + 1
    assert k_fault - k0 <= limit + 1
    assert kind in result.summary['fault']
    # zero torque from the FAULT on: no command, the bridge's D/A outputs disabled
    assert np.all(result.series[k_fault:, [COL[f'cmd_{j}'] for j in runner.joint_names]] == 0.0)
    assert np.all(enabled[k_zero:] == 0.0)
    assert not runner.mock.dac.outputs_enabled


def test_dropped_dac_commands_zero_the_motors_and_fault() -> None:
    """D/A command frames that stop: the D/A board's watchdog zeroes its outputs.

    The bridge sees the acknowledgement lag (dac_ack_mismatch at 10 frames): FAULT.
    """
    from hardware_bridge.bridge.core import ACK_LAG_FAULT

    spec = replace(SHORT, duration_s=1.1,
                   faults={'f': {'kind': 'drop_frame', 'target': 'DAC_COMMAND',
                                 'start_s': FAULT_AT}})
    runner = LockstepRunner(spec, stage_timing=False)
    outputs = []
    runner.open()
    try:
        for _ in range(runner.n_ticks):
            runner.step()
            outputs.append(runner.mock.dac.outputs_enabled)
    finally:
        runner.close()
    k0 = round(FAULT_AT * 1000)
    k_off = k0 + outputs[k0:].index(False)
    t_fault, state, reason = runner.supervisor.transitions[-1]
    k_fault = round(t_fault * 1000)
    print(f'dropped D/A commands: the D/A board zeroes its outputs {k_off - k0} cycles after, '
          f'the supervisor FAULTs {k_fault - k0} cycles after ({reason[:40]}...)')
    assert k_off - k0 <= runner.mock_config.motors.watchdog_s * 1000 + 1
    assert str(state) == 'fault' and 'dac_ack_mismatch' in reason
    assert k_fault - k0 <= ACK_LAG_FAULT


def test_estop_latched_until_reset() -> None:
    runner = LockstepRunner(SHORT, stage_timing=False)
    with runner:
        for _ in range(800):
            runner.step()
        assert str(runner.supervisor.state) == 'balance'
        runner.supervisor.stop('test e-stop')
        for _ in range(300):
            cmd = runner.step()
            assert str(cmd.state) == 'estop' and not cmd.enabled
            assert all(e == 0.0 for e in cmd.effort_nm)
        assert not runner.mock.dac.outputs_enabled
        assert runner.reset_faults() is None
        states = [str(runner.step().state) for _ in range(20)]
    assert 'init' in states[:2] or states[0] == 'hold'
    assert states[-1] == 'hold'
    assert runner.supervisor.transitions[-1][1] == 'hold'


def test_unstable_gains_refused() -> None:
    """At set-up (nothing opened) and while running (the law unchanged)."""
    from biped_balance.lockstep.scenarios import PlaneGains

    unstable = replace(SHORT, sagittal=PlaneGains('gc-cop', 0.001, 20.0, 400.0))
    with pytest.raises(ValueError, match=r'sagittal.*unstable.*Routh-Hurwitz'):
        LockstepRunner(unstable)
    runner = LockstepRunner(SHORT, stage_timing=False)
    with runner:
        for _ in range(700):
            runner.step()
        reason = runner.supervisor.set_gains('sagittal', kf=400.0)
        assert reason is not None and 'unstable' in reason
        assert runner.supervisor.set_gains('frontal', kd=-1.0) is not None
        for _ in range(100):
            cmd = runner.step()
        assert str(cmd.state) == 'balance'
        assert runner.supervisor.set_gains('sagittal', kf=80.0) is None


def test_open_failure_leaves_nothing_open(tmp_path) -> None:
    (tmp_path / 'bag').mkdir()
    runner = LockstepRunner(SHORT, tmp_path / 'bag')
    with pytest.raises(FileExistsError):
        runner.open()
