"""The constrained law with its push observer in lockstep: larger pushes, normal balancing kept.

The observer as shipped uses the load cells' measurement (`push_cell_bandwidth_radps`);
the tests of the angle path alone set it to 0.

docs/constrained-law.md has the bisection's figures; these are single trials around them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_balance.lockstep.runner import COL, LockstepRunner
from biped_balance.lockstep.scenarios import RunSpec, builtin_scenario

START_S = 2.5


def _push(size_n: float, observer: str, **options) -> RunSpec:
    # bench_loop's push: on the body's CoM along x, rising in 10 ms, held
    profile = {'times_s': [0.0, START_S, START_S + 0.01], 'values': [0.0, 0.0, size_n]}
    return RunSpec(name='push', duration_s=START_S + 3.0, control_law='constrained',
                   push_observer=observer, push_x=profile, **options)


def _run(spec: RunSpec):
    runner = LockstepRunner(spec, stage_timing=False)
    result = runner.run()
    survived = result.survived
    return survived, result.series, runner.supervisor


@pytest.mark.parametrize('size_n', [9.75, -9.75])
def test_the_observer_survives_a_push_the_law_without_it_falls_at(size_n):
    # 9.75 N: the constrained law without the observer (the law as it was, to the bit)
    # survives 9.25 N and falls here, the ankle past its 0.5 rad limit
    survived, series, sup = _run(_push(size_n, 'on', push_cell_bandwidth_radps=0.0))
    assert survived
    observer = sup.push['sagittal']
    # the steady push's moment, F L (L = 0.15 m), is what the observer estimates
    assert observer.moment_nm == pytest.approx(size_n * 0.15, rel=0.1)
    # the body ends leaning into the push (the CoP integral's work), its CoP back near the
    # centre
    assert np.sign(series[-1, COL['true_ankle_pitch_rad']]) == -np.sign(size_n)
    assert abs(series[-1, COL['cop_x_m']]) < 0.02
    off, _, _ = _run(_push(size_n, 'off'))
    assert not off


@pytest.mark.parametrize('size_n', [10.5, -10.5])
def test_with_the_cells_the_observer_survives_a_push_the_angle_alone_falls_at(size_n):
    # the observer as shipped (the load cells' measurement on) survives 10.5 N both signs;
    # on the angle path alone (the observer before the cells) 9.75 N is the largest
    survived, series, sup = _run(_push(size_n, 'on'))
    assert survived
    observer = sup.push['sagittal']
    assert observer.cell_bandwidth_radps > 0.0
    assert observer.moment_nm == pytest.approx(size_n * 0.15, rel=0.1)
    assert np.sign(series[-1, COL['true_ankle_pitch_rad']]) == -np.sign(size_n)
    angle_only, _, _ = _run(_push(size_n, 'on', push_cell_bandwidth_radps=0.0))
    assert not angle_only


@pytest.mark.parametrize(('scenario', 'duration_s'), [('pilot-slope', 12.0), ('push', 8.0),
                                                       ('frontal-slope', 12.0)])
def test_normal_balancing_with_the_cells_warns_nothing(scenario, duration_s):
    # the load cells' measurement on (the default): the slopes' flattening starting at once
    # gets a few cycles of a small feed-forward (pilot-slope: about 17 cycles, < 0.2 N·m),
    # no margin warning, no fall
    base = replace(builtin_scenario(scenario).runs[0], duration_s=duration_s,
                   control_law='constrained')
    ok, series, sup = _run(base)
    assert ok
    assert all(o.cell_bandwidth_radps > 0.0 for o in sup.push.values())
    for column in ('margin_sagittal.warning', 'margin_frontal.warning'):
        assert not np.any(series[:, COL[column]] > 0.5)


@pytest.mark.parametrize(('scenario', 'duration_s'), [('pilot-slope', 12.0), ('push', 8.0),
                                                       ('frontal-slope', 12.0)])
def test_normal_balancing_is_the_constrained_laws_to_the_bit(scenario, duration_s):
    # the angle path alone: the slopes' flattening (0.11 rad/s started and stopped at once)
    # and the steady push (4 N over 0.5 s) stay inside the dead band: the law is the one
    # without the observer
    base = replace(builtin_scenario(scenario).runs[0], duration_s=duration_s,
                   control_law='constrained', push_cell_bandwidth_radps=0.0)
    ok_on, on, sup = _run(replace(base, push_observer='on'))
    ok_off, off, _ = _run(replace(base, push_observer='off'))
    assert ok_on and ok_off
    assert all(o.feedforward_nm == 0.0 for o in sup.push.values())
    for column in ('sagittal_torque_nm', 'frontal_torque_nm', 'margin_sagittal.warning',
                   'margin_frontal.warning'):
        assert np.array_equal(on[:, COL[column]], off[:, COL[column]])
