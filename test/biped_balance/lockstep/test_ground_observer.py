"""The constrained law with its ground observer in lockstep: larger steps, normal balancing kept.

docs/constrained-law.md has the bisection's figures; these are single trials around them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_balance.lockstep.runner import COL, LockstepRunner
from biped_balance.lockstep.scenarios import RunSpec, builtin_scenario

START_S = 2.5


def _step(size_rad: float, observer: str) -> RunSpec:
    profile = {'times_s': [0.0, START_S, START_S + 0.1], 'values': [0.0, 0.0, size_rad]}
    return RunSpec(name='step', duration_s=START_S + 3.0, control_law='constrained',
                   ground_observer=observer, ground_pitch=profile)


def _run(spec: RunSpec):
    runner = LockstepRunner(spec, stage_timing=False)
    result = runner.run()
    survived = result.survived
    return survived, result.series, runner.supervisor


@pytest.mark.parametrize('size_rad', [0.45, -0.45])
def test_the_observer_survives_a_step_of_0_8_times_the_no_tip_bound(size_rad):
    # 0.45 rad >= 0.8 x 0.560: the shipped constrained law falls (it survives 0.305)
    survived, series, sup = _run(_step(size_rad, 'on'))
    assert survived
    observer = sup.ground['sagittal']
    assert observer.steps == 1
    assert observer.ground_angle_rad == pytest.approx(size_rad, abs=0.01)
    # the body ends upright in space (the ankle at about -alpha), not CoP-centred
    body = series[-1, COL['true_ankle_pitch_rad']] + series[-1, COL['ground_pitch_rad']]
    assert abs(body) < 0.05
    assert not _run(_step(size_rad, 'off'))[0]


@pytest.mark.parametrize(('scenario', 'duration_s'), [('pilot-slope', 12.0), ('push', 8.0)])
def test_normal_balancing_is_the_constrained_laws_to_the_bit(scenario, duration_s):
    # the pilot slope's flattening (0.11 rad/s) and the steady push never start the
    # observer's moving mode: the law sees the ankle plus a ground of 0, as without it.
    # (The push observer, which runs only with the ground observer, on its angle path: its
    # load-cell measurement gives the flattening's start a few cycles of a small
    # feed-forward, test_push_observer.py.)
    base = replace(builtin_scenario(scenario).runs[0], duration_s=duration_s,
                   control_law='constrained', push_cell_bandwidth_radps=0.0)
    ok_on, on, sup = _run(replace(base, ground_observer='on'))
    ok_off, off, _ = _run(replace(base, ground_observer='off'))
    assert ok_on and ok_off
    assert all(o.steps == 0 for o in sup.ground.values())
    for column in ('sagittal_torque_nm', 'frontal_torque_nm', 'margin_sagittal.warning'):
        assert np.array_equal(on[:, COL[column]], off[:, COL[column]])


@pytest.mark.parametrize('size_rad', [0.0725, -0.0725, -0.075, -0.0775])
def test_the_end_of_a_ramp_not_seen_at_its_start_is_not_taken_for_a_step(size_rad):
    """Steps whose 0.1 s ramp (0.7-0.8 rad/s) is at the edge of the observer's threshold.

    Their start was not seen, their end was (a jump of the ankle rate like the start of a
    ramp the other way): followed from a body state off by the whole ramp, the law was sent
    the wrong way and these steps tipped the robot over (the observer off survives them).
    A jump now counts only after the ankle was quiet for `quiet_s`.
    """
    survived, _series, sup = _run(_step(size_rad, 'on'))
    assert survived
    assert sup.ground['sagittal'].steps == 0
