"""The constrained law's added damping in lockstep.

Larger steps survived, normal balancing left alone by its dead band (docs/constrained-law.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_balance.lockstep.runner import COL, LockstepRunner
from biped_balance.lockstep.scenarios import RunSpec, builtin_scenario

START_S = 2.5


def _step(size_rad: float, **options: float) -> RunSpec:
    # the damping's own effect: the ground observer off (with it on, the undamped law
    # survives these steps too: test_ground_observer.py)
    profile = {'times_s': [0.0, START_S, START_S + 0.1], 'values': [0.0, 0.0, size_rad]}
    return RunSpec(name='step', duration_s=START_S + 2.0, control_law='constrained',
                   ground_observer='off', ground_pitch=profile, **options)


def _survived(spec: RunSpec) -> bool:
    result = LockstepRunner(spec, stage_timing=False).run()
    return result.survived


@pytest.mark.parametrize('size_rad', [0.25, -0.25])
def test_the_damped_constrained_law_survives_a_step_the_undamped_one_does_not(size_rad):
    assert _survived(_step(size_rad))
    assert not _survived(_step(size_rad, constrained_damping_ratio=0.0))


def _warning_cycles(**options: float) -> int:
    spec = replace(builtin_scenario('pilot-slope').runs[0], duration_s=12.0,
                   control_law='constrained', **options)
    series = LockstepRunner(spec, stage_timing=False).run().series
    warned = ((series[:, COL['margin_sagittal.warning']] > 0.5)
              | (series[:, COL['margin_frontal.warning']] > 0.5))
    return int(np.count_nonzero(warned))


def test_the_dead_band_keeps_the_pilot_slopes_flattening_free_of_warnings():
    # the flattening (10-11 s) moves the ankle at 0.11 rad/s: without a dead band the added
    # damping steps the torque with it and the margin warns; with the default band it does not
    assert _warning_cycles() == 0
    assert _warning_cycles(constrained_damping_deadband_radps=0.0) > 0
