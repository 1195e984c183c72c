"""The paper's experiment through the mock's frames: its experimental gains behave as on the robot.

A minimal stand-in for the bridge (nominal calibration, encoder unwrap, a filtered
difference for the velocity) closes the loop with the balance core's controller on the
frames the mock sends, so the test needs nothing of `hardware_bridge.bridge`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from balance_controller.control_law import BalanceController, BalanceLaw, LawKind
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.mock import (
    DEFAULT_JOINTS,
    MockConfig,
    MockHardware,
    PiecewiseLinear,
    RobotParams,
    Scenario,
)
from hardware_bridge.mock.frames import cell_signal, joint_token

DT = 0.001
GEARS = {'left_ankle_roll': 66, 'right_ankle_roll': 66, 'left_ankle_pitch': 28,
         'right_ankle_pitch': 28, 'leg_swing': 111, 'lateral_sway': 111}


def run_experiment(mock: MockHardware, theta0: float, gains: tuple[float, float, float],
                   duration_s: float) -> list[tuple[float, float, float, str]]:
    """Closed loop on the frames; returns (t, true pitch, true CoP x, contact) every 0.5 s."""
    params = mock.physics.plane_params
    kd, kp, kf = gains
    ctrl = {p: BalanceController(BalanceLaw(kind=LawKind.GC_COP, kd=kd, kp=kp, kf=kf,
                                            theta_d_rad=theta0 if p == 'sagittal' else 0.0),
                                 params[p])
            for p in ('sagittal', 'frontal')}
    positions = mock.physics.cell_positions_m
    group = mock.frames.command_groups[0]
    start = None
    prev: dict[str, float] | None = None
    vel = {'sagittal': 0.0, 'frontal': 0.0}
    smooth = 1.0 - math.exp(-2 * math.pi * 30.0 * DT)       # 30 Hz differentiating filter
    commands = []
    log = []
    for k in range(1, round(duration_s / DT) + 1):
        sig: dict[str, int] = {}
        for _, msg in mock.step(k * DT, commands):
            sig.update(mock.codec.decode(msg).signals)
        forces = [(sig[cell_signal(c)] - 5000) * 0.001 for c in CELL_NAMES]
        counts = [sig[f'ENC_{joint_token(j)}'] for j in JOINT_NAMES]
        start = start or counts
        q = {j: 2 * math.pi * ((c - c0 + 32768) % 65536 - 32768) / (2000 * GEARS[j])
             for j, c, c0 in zip(JOINT_NAMES, counts, start, strict=True)}
        theta = {'sagittal': theta0 + 0.5 * (q['left_ankle_pitch'] + q['right_ankle_pitch']),
                 'frontal': -0.5 * (q['left_ankle_roll'] + q['right_ankle_roll'])}
        if prev is not None:
            for p in vel:
                vel[p] += smooth * ((theta[p] - prev[p]) / DT - vel[p])
        prev = theta
        total = sum(forces)
        cop = (sum(f * x for f, (x, _) in zip(forces, positions, strict=True)) / total,
               sum(f * y for f, (_, y) in zip(forces, positions, strict=True)) / total)
        tau_s = ctrl['sagittal'].update(DT, theta['sagittal'], vel['sagittal'], cop_m=cop[0])
        tau_f = ctrl['frontal'].update(DT, theta['frontal'], vel['frontal'], cop_m=cop[1])
        effort = {'left_ankle_pitch': tau_s / 2, 'right_ankle_pitch': tau_s / 2,
                  'left_ankle_roll': -tau_f / 2, 'right_ankle_roll': -tau_f / 2}
        signals = {group.counter_signal: k & 0xFF, group.status_signal: 1}
        for name, j in group.channels:
            code = round(effort.get(JOINT_NAMES[j], 0.0) / mock.drive.nm_per_code[j])
            signals[name] = max(-32768, min(32767, code))
        commands = [mock.codec.encode(group.message, signals)]
        if k % 500 == 0:
            t = mock.truth()
            cop_x = t.cop_in_base_m[0] if t.cop_in_base_m else math.nan
            log.append((k * DT, t.joint_angle_rad['left_ankle_pitch'], cop_x,
                        t.sagittal.contact.name))
            if t.sagittal.contact.name == 'FALLEN':
                break
    return log


def paper_mock(joints=None, slope: float = -0.11) -> tuple[MockHardware, float]:
    # the posture that puts the CoM over the sole centre on the slope (ankle 65 mm up)
    theta0 = -slope + math.asin(0.065 * math.sin(-slope) / 0.15)
    scenario = Scenario(ground_pitch=PiecewiseLinear([0.0, 10.0, 10.5], [slope, slope, 0.0]))
    config = MockConfig(seed=1, robot=RobotParams(initial_sagittal_theta_rad=theta0),
                        scenario=scenario, joints=joints or dict(DEFAULT_JOINTS))
    return MockHardware(config), theta0


def test_pilot_gains_hold_the_robot_through_the_slope_flattening():
    mock, theta0 = paper_mock()
    assert theta0 == pytest.approx(0.1576, abs=1e-4)   # the paper's expected 0.156
    log = run_experiment(mock, theta0, (0.001, 20.0, 90.0), 15.0)   # Sec. 4.2 gains
    assert all(contact != 'FALLEN' for *_, contact in log)
    on_slope = {round(t, 1): (q, cop) for t, q, cop, _ in log}
    q10, cop10 = on_slope[10.0]
    assert q10 == pytest.approx(0.1576, abs=0.01), 'stands on the slope, CoM over the sole'
    assert abs(cop10) < 0.005
    q15, cop15 = on_slope[15.0]
    assert abs(q10 - q15) == pytest.approx(0.156, abs=0.02), 'paper: 0.161 rad displacement'
    assert abs(cop15) < 0.01, 'the CoP is brought back to the sole centre'


def test_with_little_friction_the_pilot_gains_fall():
    thin = {j: replace(p, viscous_nms_per_rad=0.02, coulomb_nm=0.03)
            for j, p in DEFAULT_JOINTS.items()}
    mock, theta0 = paper_mock(thin)
    log = run_experiment(mock, theta0, (0.001, 20.0, 90.0), 6.0)
    assert log[-1][3] in ('FALLEN', 'ON_TOE', 'ON_HEEL'), log[-1]
