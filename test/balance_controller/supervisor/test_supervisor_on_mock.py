"""The supervisor closes the loop on the mock's frames: the paper's Sec. 4.2 pilot experiment.

No bridge: a minimal nominal decoding (cells at 1000 counts/N over 5000, encoders unwrapped
and offset by the initial posture, as a calibrated bridge reports them, a 30 Hz filtered
difference for the velocity) feeds the CoP estimator and the supervisor; the commands go
back as D/A frames. The full loop over CAN is the lockstep runner's (biped_balance).
"""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.cop_estimator import CopEstimator
from balance_controller.supervisor import (
    PAPER_PILOT_LAW,
    BalanceSupervisor,
    SupervisorConfig,
    SupervisorInputs,
)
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
SLOPE_RAD = -0.11
FLATTEN_S = 6.0


def run_pilot(duration_s: float) -> tuple[BalanceSupervisor, list[tuple], float]:
    """HOLD 2 s, then law (20); the slope flattened at FLATTEN_S within 0.5 s."""
    theta0 = -SLOPE_RAD + math.asin(0.065 * math.sin(-SLOPE_RAD) / 0.15)
    scenario = Scenario(ground_pitch=PiecewiseLinear([0.0, FLATTEN_S, FLATTEN_S + 0.5],
                                                     [SLOPE_RAD, SLOPE_RAD, 0.0]))
    mock = MockHardware(MockConfig(seed=1, robot=RobotParams(initial_sagittal_theta_rad=theta0),
                                   scenario=scenario, joints=dict(DEFAULT_JOINTS)))
    params = mock.physics.plane_params
    # The paper's gains in the sagittal plane; the frontal plane with the same force-unit
    # K_f (its half-width 0.115 m against 0.07 m), which its linearised loop accepts.
    frontal = BalanceLaw(kind=LawKind.GC_COP, kd=0.001, kp=20.0,
                         kf=90.0 * params['sagittal'].foot_half_length_m
                         / params['frontal'].foot_half_length_m)
    sup = BalanceSupervisor(SupervisorConfig(PAPER_PILOT_LAW, frontal, params['sagittal'],
                                             params['frontal']))
    est = CopEstimator()
    group = mock.frames.command_groups[0]
    gears = {j: DEFAULT_JOINTS[j].gear_ratio for j in JOINT_NAMES}
    offset = {'left_ankle_pitch': theta0, 'right_ankle_pitch': theta0}
    smooth = 1.0 - math.exp(-2 * math.pi * 30.0 * DT)
    start = prev = None
    vel = [0.0] * len(JOINT_NAMES)
    commands: list = []
    log = []
    for k in range(1, round(duration_s / DT) + 1):
        t = k * DT
        sig: dict[str, int] = {}
        for _, msg in mock.step(t, commands):
            sig.update(mock.codec.decode(msg).signals)
        cells = tuple((sig[cell_signal(c)] - 5000) * 0.001 for c in CELL_NAMES)
        counts = [sig[f'ENC_{joint_token(j)}'] for j in JOINT_NAMES]
        start = start or counts
        q = [offset.get(j, 0.0)
             + 2 * math.pi * ((c - c0 + 32768) % 65536 - 32768) / (2000 * gears[j])
             for j, c, c0 in zip(JOINT_NAMES, counts, start, strict=True)]
        if prev is not None:
            vel = [v + smooth * ((a - b) / DT - v) for v, a, b in zip(vel, q, prev, strict=True)]
        prev = q
        cmd = sup.update(t, SupervisorInputs(t, JOINT_NAMES, tuple(q), tuple(vel),
                                             est.update_from_cells(t, cells), cells, True))
        effort = dict(zip(cmd.joint_names, cmd.effort_nm, strict=True))
        signals = {group.counter_signal: k & 0xFF, group.status_signal: int(cmd.enabled)}
        for name, j in group.channels:
            code = round(effort[JOINT_NAMES[j]] / mock.drive.nm_per_code[j])
            signals[name] = max(-32768, min(32767, code))
        commands = [mock.codec.encode(group.message, signals)]
        truth = mock.truth()
        log.append((t, cmd.state, cmd.sagittal_torque_nm,
                    truth.joint_angle_rad['right_ankle_pitch'], truth.cop_in_base_m,
                    truth.sagittal.contact.name))
    return sup, log, theta0


@pytest.fixture(scope='module')
def pilot():
    return run_pilot(FLATTEN_S + 10.0)


def test_hold_two_seconds_then_balance_without_a_torque_step(pilot):
    sup, log, _ = pilot
    assert [(round(t, 3), s) for t, s, _ in sup.transitions] == [
        (0.001, 'init'), (0.001, 'hold'), (2.001, 'balance')]
    i = next(i for i, row in enumerate(log) if row[1] == 'balance')
    before, at = log[i - 1][2], log[i][2]
    assert abs(at - before) < 1e-3 < abs(before), (before, at)


def test_paper_gains_keep_the_mock_standing_and_bring_the_cop_back(pilot):
    sup, log, theta0 = pilot
    assert sup.state == 'balance', sup.fault_reason
    assert all(row[5] == 'FLAT' for row in log), 'no contact lost'
    by_t = {round(row[0], 3): row for row in log}
    on_slope, flat = by_t[FLATTEN_S], by_t[FLATTEN_S + 10.0]
    assert abs(on_slope[4][0]) < 0.005
    late = [abs(row[4][0]) for row in log if row[0] >= FLATTEN_S + 5.0]
    assert max(late) < 0.005, 'CoP within 5 mm of the centre 5 s after the change, and stays'
    assert abs(flat[2]) < 0.05, 'torque near zero at rest'
    # The paper's expected displacement: 0.156 rad (0.11 rad slope, 65 mm ankle height).
    assert on_slope[3] - flat[3] == pytest.approx(theta0, rel=0.1)
