"""How a run starts: the balanced posture, then the HOLD PD's sag on a slope (measured).

A scenario starts the mock in the posture the balance law settles to (`start_balanced`:
the CoP at the sole centre with the law's steady torque). HOLD's joint PD holds the
posture captured at INIT -> HOLD with zero torque there, so on a slope nothing holds the
body's gravity moment about the ankle, M g h sin(alpha) (the CoP centred puts the CoM over
the sole centre, h sin(alpha) beside the ankle): the body sags until the PD's stiffness
(both ankles, 2 K_p) minus gravity's (M g L) holds it, by
dq = M g h sin(alpha) / (2 K_p,hold - M g L). The law then brings it back.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import PILOT_SLOPE_RAD, builtin_scenario
from hardware_bridge.mock import RobotParams


def _hold_run(name: str) -> tuple[LockstepRunner, object]:
    spec = replace(builtin_scenario(name).runs[0], duration_s=2.0)
    runner = LockstepRunner(spec)
    return runner, runner.run()


def _sag_rad(runner: LockstepRunner) -> float:
    robot = RobotParams()
    config = runner.supervisor.config
    weight = robot.body_mass_kg * robot.gravity_mps2
    moment = weight * robot.ankle_height_m * math.sin(PILOT_SLOPE_RAD)
    return moment / (2 * config.hold_kp_nm_per_rad - weight * robot.com_height_m)


@pytest.mark.parametrize(('scenario', 'joint', 'cop', 'sign'), [
    ('pilot-slope', 'q_left_ankle_pitch', 'cop_x_m', 1.0),
    ('frontal-slope', 'q_left_ankle_roll', 'cop_y_m', -1.0),
])
def test_on_a_slope_the_hold_pd_lets_the_body_sag_by_the_closed_form(scenario, joint, cop,
                                                                    sign):
    runner, result = _hold_run(scenario)
    t, q, c = result.column('t_s'), result.column(joint), result.column(cop)
    # t = 0: the law's posture (0.1576 rad), no torque yet, the CoP where the free ankle
    # puts it (-8.6 mm / -8.1 mm measured), not centred
    assert sign * q[0] == pytest.approx(0.1576, abs=5e-4)
    assert -10e-3 < c[0] < -6e-3
    # the end of HOLD: sagged by the closed form, steady, the CoP a few mm off the centre
    end = t >= 1.9
    sag = sign * (q[end].mean() - q[0])
    assert sag == pytest.approx(_sag_rad(runner), rel=0.05)    # 0.0173 rad
    assert np.ptp(q[t >= 1.0]) < 1.5e-3                           # held still
    assert 1e-3 < abs(c[end].mean()) < 4e-3                       # +2.2 / +2.4 mm


def test_on_flat_ground_the_start_is_settled():
    _, result = _hold_run('push')
    q, c = result.column('q_left_ankle_pitch'), result.column('cop_x_m')
    assert np.max(np.abs(q)) < 1e-4 and np.max(np.abs(c[np.isfinite(c)])) < 1e-3
