"""The mock's physics: slope statics against hand-computed reactions, cell distribution, contact."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.model import Contact
from hardware_bridge.mock import MockHardware, PiecewiseLinear, Scenario
from hardware_bridge.mock.frames import cell_signal
from hardware_bridge.mock.physics import LiftOffDistribution

DT = 0.001
G = 9.81
M, MF, L, H = 3.62, 0.50, 0.15, 0.065  # body, feet, CoM height, ankle height (the defaults)


def joint_nm_per_code(ratio: float, efficiency: float) -> float:
    return 10.0 / 32768 * 0.3 * 0.0234 * ratio * efficiency


def static_theta(alpha: float, push_n: float, tau: float) -> float:
    """Paper eq. 3 at rest: (Mg - Fy) L sin(th) + Fx L cos(th) + tau = 0, Fx/Fy of eq. 21."""
    fx = M * G * math.sin(alpha) + push_n
    fy = M * G * (1 - math.cos(alpha))
    a, b = (M * G - fy) * L, fx * L
    return math.asin(-tau / math.hypot(a, b)) - math.atan2(b, a)


def run(mock: MockHardware, cycles: int, commands) -> None:
    t0 = mock.time_s
    for k in range(1, cycles + 1):
        mock.step(t0 + k * DT, commands)


@pytest.mark.parametrize(('pitch', 'push_x', 'code'), [
    (0.08, 0.0, 8000),     # downhill slope, the body held back by the ankles
    (-0.11, 0.0, -6000),   # the paper's upward slope
    (0.0, 4.0, 3000),      # a steady push forward on flat ground
])
def test_sagittal_statics_match_hand_computed_reactions(quiet_config, make_command, pitch,
                                                        push_x, code):
    tau = 2 * code * joint_nm_per_code(28, 0.80)       # both ankle pitch joints
    theta0 = static_theta(pitch, push_x, tau)
    config = replace(
        quiet_config,
        robot=replace(quiet_config.robot, initial_sagittal_theta_rad=theta0),
        motors=replace(quiet_config.motors, actuation_delay_cycles=0),
        scenario=Scenario(ground_pitch=PiecewiseLinear.constant(pitch),
                          push_x=PiecewiseLinear.constant(push_x)),
    )
    mock = MockHardware(config)
    cmd = make_command(mock, {'left_ankle_pitch': code, 'right_ankle_pitch': code})
    run(mock, 50, cmd)
    truth = mock.truth()
    assert truth.joint_angle_rad['left_ankle_pitch'] == pytest.approx(theta0, abs=1e-9)
    # eq. 5 with the ankle height: F_H - F_T = (tau - h F_x) / l, F_H + F_T = m g + M g cos a
    fx = M * G * math.sin(pitch) + push_x
    total = MF * G + M * G * math.cos(pitch)
    diff = (tau - H * fx) / 0.07
    heel, toe = (total + diff) / 2, (total - diff) / 2
    assert truth.sagittal.heel_n == pytest.approx(heel, abs=1e-6)
    assert truth.sagittal.toe_n == pytest.approx(toe, abs=1e-6)
    assert truth.sagittal.contact == Contact.FLAT
    # the frontal plane is flat and unloaded sideways: the 4 columns share equally
    for cell in CELL_NAMES:
        expected = (toe if '_front_' in cell else heel) / 4
        assert truth.cell_force_n[cell] == pytest.approx(expected, abs=1e-6)
    assert truth.cop_in_base_m[0] == pytest.approx(0.07 * (toe - heel) / total, abs=1e-9)
    assert truth.cop_in_base_m[1] == pytest.approx(0.0, abs=1e-9)
    # and the A/D frame carries them at 1000 counts/N over a 5000-count offset
    adc = mock.codec.decode(mock.step(mock.time_s + DT, cmd)[0][1]).signals
    for cell in CELL_NAMES:
        assert adc[cell_signal(cell)] == round(5000 + 1000 * truth.cell_force_n[cell])


def test_frontal_statics_match_hand_computed_reactions(quiet_config, make_command):
    roll = 0.05                        # left side up: the frontal plane's alpha is -0.05
    code = -5000
    effort = code * joint_nm_per_code(66, 0.75)
    tau = -(effort + effort)           # frontal theta = -roll, tau = -sum of efforts
    alpha = -roll
    theta0 = static_theta(alpha, 0.0, tau)
    config = replace(
        quiet_config,
        robot=replace(quiet_config.robot, initial_frontal_theta_rad=theta0),
        motors=replace(quiet_config.motors, actuation_delay_cycles=0),
        scenario=Scenario(ground_roll=PiecewiseLinear.constant(roll)),
    )
    mock = MockHardware(config)
    cmd = make_command(mock, {'left_ankle_roll': code, 'right_ankle_roll': code})
    run(mock, 50, cmd)
    truth = mock.truth()
    assert truth.joint_angle_rad['left_ankle_roll'] == pytest.approx(-theta0, abs=1e-9)
    fx = M * G * math.sin(alpha)
    total = MF * G + M * G * math.cos(alpha)
    half = 0.115                        # right foot's right cells .. left foot's left cells
    diff = (tau - H * fx) / half
    right_edge, left_edge = (total + diff) / 2, (total - diff) / 2
    assert truth.frontal.heel_n == pytest.approx(right_edge, abs=1e-6)
    assert truth.frontal.toe_n == pytest.approx(left_edge, abs=1e-6)
    cop_y = half * (left_edge - right_edge) / total
    assert truth.cop_in_base_m[1] == pytest.approx(cop_y, abs=1e-9)
    assert truth.total_force_n == pytest.approx(total, abs=1e-6)
    # all four columns in contact: the rigid-sole law w_j = 1/4 + y p_j / sum(p^2)
    columns = {-0.115: 0.0, -0.035: 0.0, 0.035: 0.0, 0.115: 0.0}
    for cell, force in truth.cell_force_n.items():
        foot, _, side = cell.split('_')
        y = (0.075 if foot == 'left' else -0.075) + (0.04 if side == 'left' else -0.04)
        columns[round(y, 3)] += force
    spread = sum(p * p for p in columns)
    assert abs(cop_y) < 0.25 * spread / 0.115
    for p, force in columns.items():
        assert force == pytest.approx(total * (0.25 + cop_y * p / spread), abs=1e-6)


def test_large_torque_tips_the_foot_onto_the_heel(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    full = 32767  # 2 x 1.572 N m: (F_H - F_T) = tau / l > the weight, the toe lifts
    cmd = make_command(mock, {'left_ankle_pitch': full, 'right_ankle_pitch': full})
    run(mock, 20, cmd)
    truth = mock.truth()
    assert truth.sagittal.contact == Contact.ON_HEEL
    assert truth.sagittal.foot_angle_rad < 0.0
    assert truth.sagittal.toe_n == 0.0
    for cell in CELL_NAMES:
        if '_front_' in cell:
            assert truth.cell_force_n[cell] == 0.0
        else:
            assert truth.cell_force_n[cell] > 1.0
    assert truth.cop_in_base_m[0] == pytest.approx(-0.07)
    # the saturated channels show in the ack
    ack = mock.codec.decode(mock.step(mock.time_s + DT, cmd)[2][1]).signals
    assert ack['DACACK_SATURATED'] == (1 << 2) | (1 << 3)


def test_moving_ground_keeps_the_body_absolute_rate(quiet_config):
    # zero torque, flat start; the ground pitches toe-down at 0.2 rad/s from t = 0.1 s
    ramp = PiecewiseLinear([0.1, 0.6], [0.0, 0.1], 'ground_pitch')
    mock = MockHardware(replace(quiet_config, scenario=Scenario(ground_pitch=ramp)))
    run(mock, 100, [])
    assert mock.truth().sagittal.dtheta_radps == 0.0
    mock.step(0.101)
    # the body does not turn with the ground: its angle relative to the foot rate is -0.2
    assert mock.truth().sagittal.dtheta_radps == pytest.approx(-0.2, abs=0.01)
    assert mock.truth().ground_pitch_rad == pytest.approx(0.0002)


def test_friction_law_and_net_torque(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    j = JOINT_NAMES.index('left_ankle_pitch')
    v = 0.3
    assert mock.physics.friction_torque_nm(j, v) == pytest.approx(
        0.15 * v + 0.03 * math.tanh(v / 0.01))
    assert mock.physics.friction_torque_nm(j, -v) == pytest.approx(
        -mock.physics.friction_torque_nm(j, v))
    cmd = make_command(mock, {'left_ankle_pitch': 20000, 'right_ankle_pitch': 20000})
    run(mock, 30, cmd)
    truth = mock.truth()
    w = truth.joint_velocity_radps['left_ankle_pitch']
    assert w > 0.05, 'the body moves toward the toe'
    for name in ('left_ankle_pitch', 'right_ankle_pitch'):
        assert truth.friction_torque_nm[name] > 0.03
        assert truth.joint_torque_nm[name] == pytest.approx(
            truth.motor_torque_nm[name] - truth.friction_torque_nm[name])


def test_rotor_inertia_is_reflected_into_the_planes(quiet_config):
    mock = MockHardware(quiet_config)
    params = mock.physics.plane_params
    assert params['sagittal'].body_inertia_kgm2 == pytest.approx(0.097 + 2 * 28**2 * 1.08e-6)
    assert params['frontal'].body_inertia_kgm2 == pytest.approx(0.119 + 2 * 66**2 * 1.08e-6)
    assert params['sagittal'].foot_half_length_m == 0.07
    assert params['frontal'].foot_half_length_m == pytest.approx(0.115)
    assert params['sagittal'].ankle_height_m == 0.065


@given(st.floats(-0.2, 0.2), st.sampled_from([(-0.07, 0.07),
                                               (-0.115, -0.035, 0.035, 0.115)]))
def test_lift_off_distribution_keeps_total_and_centre(cop, positions):
    split = LiftOffDistribution(positions)
    w = split.weights(cop)
    assert all(x >= 0.0 for x in w)
    assert sum(w) == pytest.approx(1.0)
    clipped = min(max(cop, positions[0]), positions[-1])
    assert sum(x * p for x, p in zip(w, positions, strict=True)) == pytest.approx(
        clipped, abs=1e-12)


def test_lift_off_distribution_is_continuous():
    split = LiftOffDistribution((-0.115, -0.035, 0.035, 0.115))
    prev = split.weights(-0.115)
    for k in range(1, 2301):
        w = split.weights(-0.115 + k * 1e-4)
        assert max(abs(a - b) for a, b in zip(w, prev, strict=True)) < 0.01
        prev = w
    with pytest.raises(ValueError, match='increasing'):
        LiftOffDistribution((0.1, 0.0))


def test_raw_state_read_matches_the_plant_state(quiet_config):
    from hardware_bridge.mock.physics import theta_omega

    config = replace(quiet_config, robot=replace(quiet_config.robot,
                                                 initial_sagittal_theta_rad=0.02))
    mock = MockHardware(config)
    run(mock, 30, [])
    plant = mock.physics.planes['sagittal']
    state = plant.state
    assert theta_omega(plant) == (state.theta_rad, state.dtheta_radps)
    assert state.dtheta_radps > 0.0

    class Opaque:  # a plant without the raw tuple falls back to .state
        def __init__(self, s):
            self.state = s

    assert theta_omega(Opaque(state)) == (state.theta_rad, state.dtheta_radps)


def test_large_roll_torque_lifts_the_right_foot(quiet_config, make_command):
    mock = MockHardware(quiet_config)
    # + roll effort tips the body toward -y; its reaction unloads the right edge (heel)
    cmd = make_command(mock, {'left_ankle_roll': 32767, 'right_ankle_roll': 32767})
    run(mock, 30, cmd)
    truth = mock.truth()
    assert truth.frontal.contact == Contact.ON_TOE
    assert truth.frontal.heel_n == 0.0
    for cell, force in truth.cell_force_n.items():
        if cell.startswith('right') or cell.endswith('_right'):
            assert force == 0.0, cell
        else:
            assert force > 1.0, cell
    assert truth.cop_in_base_m[1] == pytest.approx(0.115)
    assert truth.cop_in_right_sole_m is None
    assert truth.cop_in_left_sole_m[1] == pytest.approx(0.04)


def test_a_long_cycle_is_sub_stepped_like_short_ones(quiet_config):
    config = replace(quiet_config, robot=replace(quiet_config.robot,
                                                 initial_sagittal_theta_rad=0.05))
    one, many = MockHardware(config), MockHardware(config)
    one.step(0.010)
    for k in range(1, 11):
        many.step(k * 0.001)
    a, b = one.truth(), many.truth()
    assert a.sagittal.theta_rad == pytest.approx(b.sagittal.theta_rad, abs=1e-12)
    assert a.sagittal.theta_rad > 0.05
    assert a.cell_force_n == pytest.approx(b.cell_force_n, abs=1e-9)


def test_start_balanced_puts_the_com_over_the_sole_centre(quiet_config):
    scenario = Scenario(ground_pitch=PiecewiseLinear.constant(-0.11),
                        ground_roll=PiecewiseLinear.constant(0.05))
    config = replace(quiet_config, scenario=scenario,
                     robot=replace(quiet_config.robot, start_balanced=True))
    truth = MockHardware(config).truth()
    # on a slope alpha the CoM is over the sole centre when
    # h sin(alpha) + L sin(theta + alpha) = 0 (A's stationary angle without pushes)
    expected_pitch = 0.11 + math.asin(H * math.sin(0.11) / L)
    assert truth.joint_angle_rad['left_ankle_pitch'] == pytest.approx(expected_pitch, abs=1e-9)
    assert expected_pitch == pytest.approx(0.1576, abs=1e-4)
    alpha_f = -0.05                         # roll + = left up: the frontal plane's alpha < 0
    theta_f = -alpha_f - math.asin(H * math.sin(alpha_f) / L)
    assert truth.joint_angle_rad['right_ankle_roll'] == pytest.approx(-theta_f, abs=1e-9)
    assert truth.sagittal.dtheta_radps == 0.0


def test_start_balanced_refuses_an_unbalanceable_load(quiet_config):
    from hardware_bridge.mock import MockConfigError

    cases = (({'push_x': 300.0}, r'sagittal plane: the balanced posture -1\.\d+ rad is beyond'),
             ({'push_z': 40.0}, 'sagittal plane: .*cancels the weight'))
    for push, match in cases:
        scenario = Scenario(**{k: PiecewiseLinear.constant(v) for k, v in push.items()})
        config = replace(quiet_config, scenario=scenario,
                         robot=replace(quiet_config.robot, start_balanced=True))
        with pytest.raises(MockConfigError, match=match):
            MockHardware(config)
    with pytest.raises(MockConfigError, match='start_balanced must be true or false'):
        replace(quiet_config.robot, start_balanced='yes')
