"""Integrators on stop and re-arm, on the one control cycle (lockstep, the mock robot).

During ESTOP and FAULT the laws' integrals are frozen (the command reports the value of the
last BALANCE cycle); `reset()` sets them to zero; re-arming goes INIT -> HOLD (the PD on
the posture captured then, from zero torque) -> BALANCE (bumpless), and no joint's torque
steps by 5 % of its limit on the way. Both laws, an e-stop and a fault.
"""

from __future__ import annotations

import pytest

from balance_controller.supervisor import DEFAULT_TORQUE_LIMIT_NM
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import RunSpec

STOP_S = 3.0
RESET_S = 3.02
LIMIT_FRACTION = 0.05


def _spec(law: str, faults: dict | None = None) -> RunSpec:
    # a steady push winds the integral up to a non-zero value before the stop
    return RunSpec(name='rearm', duration_s=6.0, control_law=law,
                   push_x={'times_s': [0.0, 2.2, 2.4], 'values': [0.0, 0.0, 2.0]},
                   faults=faults or {})


def _run_with_estop(runner: LockstepRunner) -> list:
    cmds = []
    with runner:
        for k in range(runner.n_ticks):
            if k == round(STOP_S * 1000):
                runner.stop('test e-stop')
            if k == round(RESET_S * 1000):
                assert runner.reset_faults() is None
            cmds.append((k * 0.001, runner.step()))
    return cmds


def _check(cmds: list, law: str) -> None:
    states = [str(c.state) for _, c in cmds]
    first_stop = next(i for i, s in enumerate(states) if s in ('estop', 'fault'))
    assert states[first_stop - 1] == 'balance'
    frozen = cmds[first_stop - 1][1].sagittal_integral
    assert frozen != 0.0, 'the push should have wound the integral up'
    stopped = [c for _, c in cmds[first_stop:] if str(c.state) in ('estop', 'fault')]
    assert stopped and all(c.sagittal_integral == frozen for c in stopped)
    assert all(not c.enabled and max(map(abs, c.effort_nm)) == 0.0 for c in stopped)
    after = cmds[first_stop + len(stopped):]
    assert str(after[0][1].state) == 'init'
    assert all(c.sagittal_integral == 0.0 and c.frontal_integral == 0.0
               for _, c in after if str(c.state) in ('init', 'hold'))
    states_after = [str(c.state) for _, c in after]
    assert 'hold' in states_after and 'balance' in states_after, states_after[-1]
    assert states_after[-1] == 'balance'
    # no joint's torque steps by 5 % of its limit from the stop's zero through HOLD to BALANCE
    limits = DEFAULT_TORQUE_LIMIT_NM
    prev = (0.0,) * len(limits)
    worst = 0.0
    for _, c in after[: states_after.index('balance') + 50]:
        for j, (a, b) in enumerate(zip(prev, c.effort_nm, strict=True)):
            worst = max(worst, abs(b - a) / limits[j])
        prev = c.effort_nm
    assert worst < LIMIT_FRACTION, f'{law}: a step of {worst:.1%} of a joint limit'


@pytest.mark.parametrize('law', ['paper', 'constrained'])
def test_estop_freezes_the_integral_and_rearming_steps_below_5_percent(law):
    runner = LockstepRunner(_spec(law), stage_timing=False)
    _check(_run_with_estop(runner), law)


@pytest.mark.parametrize('law', ['paper', 'constrained'])
def test_fault_freezes_the_integral_and_rearming_steps_below_5_percent(law):
    # the A/D board silent for 20 ms: an upstream fault, FAULT at once; reset once it is gone
    faults = {'adc_quiet': {'kind': 'silent_board', 'target': 'adc', 'start_s': STOP_S,
                            'end_s': STOP_S + 0.02}}
    runner = LockstepRunner(_spec(law, faults), stage_timing=False)
    cmds = []
    reset_done = False
    with runner:
        for _ in range(runner.n_ticks):
            t = runner.k * 0.001
            if (not reset_done and t >= STOP_S + 0.05
                    and str(runner.supervisor.state) == 'fault'):
                assert runner.reset_faults() is None
                reset_done = True
            cmds.append((t, runner.step()))
    assert reset_done
    _check(cmds, law)
