"""The ground observer on a simulated pendulum: a slope step found, a push not taken for one."""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law.ground import (
    DEFAULT_PLANT_COULOMB_NM,
    GroundObserver,
    upright_cop_m,
)
from biped_common.model import PlaneParams, PlanePlant, PlaneState

#: The mock's sagittal plane as the controller models it (I with the rotors' share).
PARAMS = PlaneParams(body_mass_kg=3.62, com_distance_m=0.15, body_inertia_kgm2=0.0987,
                     foot_mass_kg=0.5, foot_half_length_m=0.07, ankle_height_m=0.065)
VISCOUS = 0.3
DT = 1e-3
#: The bridge's velocity filter: 50 Hz first order on the backward difference.
FILTER_A = math.exp(-2.0 * math.pi * 50.0 * DT)


def _simulate(ground, push_nm, duration_s=2.0, kp=20.0, kd=3.0, friction_scale=1.0):
    """A body held upright in space by a PD on its true angle; the observer fed the ankle.

    The plant: ``I phi'' = M g L sin(phi) + tau(k-2) - friction(joint rate) + push``, the
    torque reaching the joint two cycles after it is computed (the boards' latency), the
    ankle angle quantized like the mock's encoder (0.11 mrad) and its rate filtered like
    the bridge's. `ground(t)` and `push_nm(t)` are the disturbances. Returns the observer
    and the per-cycle (t, true ground, observed ground, true body angle, observed) rows.
    """
    obs = GroundObserver(PARAMS, VISCOUS)
    inertia = PARAMS.body_inertia_kgm2
    mgl = PARAMS.gravity_moment_nm
    phi = rate = 0.0
    commands = [0.0, 0.0]
    quantum = 2.0 * math.pi / 2000.0 / 28.0
    theta_prev = 0.0
    omega = 0.0
    rows = []
    n = round(duration_s / DT)
    for k in range(1, n + 1):
        t = k * DT
        applied = commands[-2]
        # the plant over the last cycle, 10 sub-steps
        for i in range(10):
            ts = t - DT + (i + 0.5) * DT / 10
            g_rate = (ground(ts + 1e-6) - ground(ts - 1e-6)) / 2e-6
            joint = rate - g_rate
            friction = friction_scale * (VISCOUS * joint + DEFAULT_PLANT_COULOMB_NM
                                         * math.tanh(joint / 0.01))
            acc = (mgl * math.sin(phi) + applied - friction + push_nm(ts)) / inertia
            phi += DT / 10 * (rate + 0.5 * DT / 10 * acc)
            rate += DT / 10 * acc
        theta = round((phi - ground(t)) / quantum) * quantum
        omega = FILTER_A * omega + (1.0 - FILTER_A) * (theta - theta_prev) / DT
        theta_prev = theta
        assert obs.update(DT, theta, omega, applied)
        # the controller: PD on the true body in space plus gravity compensation
        commands.append(-kp * phi - kd * rate - mgl * math.sin(phi))
        rows.append((t, ground(t), obs.ground_angle_rad, phi, obs.body_angle_rad))
    return obs, rows


def _ramp(size_rad, start_s=0.5, over_s=0.1):
    def ground(t):
        return size_rad * min(1.0, max(0.0, (t - start_s) / over_s))
    return ground


def _no_push(_t):
    return 0.0


@pytest.mark.parametrize('size_rad', [0.45, -0.45, 0.2])
def test_a_sudden_slope_step_is_followed_to_a_few_mrad(size_rad):
    obs, rows = _simulate(_ramp(size_rad), _no_push)
    assert obs.steps == 1
    assert not obs.moving
    # during the ramp and after it, the observed ground within 2 % of the step (+ 1 mrad)
    bound = 0.02 * abs(size_rad) + 1e-3
    assert max(abs(g_hat - g) for t, g, g_hat, _, _ in rows if t >= 0.5) < bound
    # and the body's angle in space with it
    assert max(abs(p_hat - p) for t, _, _, p, p_hat in rows if t >= 0.5) < bound
    assert abs(obs.ground_angle_rad - size_rad) < bound


@pytest.mark.parametrize(('friction_scale', 'bound_rad'),
                         [(0.8, 0.03), (1.2, 0.03), (0.5, 0.07), (1.5, 0.07)])
def test_the_step_is_found_with_the_friction_wrong(friction_scale, bound_rad):
    # the model's friction is the controller's parameter; the plant's 20 % or 50 % off:
    # the body's open-loop rate drifts with the friction's error over the ramp (measured
    # on this simulation: 0.018-0.025 rad at 20 %, 0.053-0.055 rad at 50 %, 0.004 exact)
    obs, _ = _simulate(_ramp(0.45), _no_push, friction_scale=friction_scale)
    assert obs.steps == 1
    assert not obs.moving
    assert abs(obs.ground_angle_rad - 0.45) < bound_rad


def _push(force_n, start_s=0.5, rise_s=0.01):
    lever = PARAMS.com_distance_m

    def push(t):
        return force_n * lever * min(1.0, max(0.0, (t - start_s) / rise_s))
    return push


@pytest.mark.parametrize('force_n', [10.0, -10.0, 30.0, -30.0])
def test_a_push_is_not_taken_for_a_ground_change(force_n):
    # up to 3x the push the mock falls at (9.25 N), rising in 10 ms: the ankle rate changes
    # by the push's acceleration, never by a jump; the ground stays where it was, exactly
    bound = GroundObserver(PARAMS, VISCOUS).push_detection_n()
    assert abs(force_n) < bound / 4.0
    obs, rows = _simulate(lambda t: 0.0, _push(force_n))
    assert obs.steps == 0
    assert max(abs(g_hat) for _, _, g_hat, _, _ in rows) == 0.0
    # the body's angle in space is the ankle's: its lean seen as a lean
    assert max(abs(p_hat - p) for _, _, _, p, p_hat in rows) < 2e-4


def test_a_blow_harder_than_the_stated_bound_is_taken_for_one():
    # the bound is what it says: a push far above it, rising within a cycle, is seen
    bound = GroundObserver(PARAMS, VISCOUS).push_detection_n()
    obs, _ = _simulate(lambda t: 0.0, _push(3.0 * bound, rise_s=1e-4), duration_s=0.52)
    assert obs.steps >= 1


def test_a_falling_body_is_not_taken_for_a_ground_change():
    # no torque at all: the body falls from a lean under gravity alone
    obs = GroundObserver(PARAMS, VISCOUS)
    plant = PlanePlant(PARAMS, PlaneState(0.05, 0.0))
    theta_prev, omega = 0.05, 0.0
    for _ in range(400):
        plant.step(0.0, DT, 0.0)
        theta = plant.state.theta_rad
        if abs(theta) > 0.5:
            break
        omega = FILTER_A * omega + (1.0 - FILTER_A) * (theta - theta_prev) / DT
        theta_prev = theta
        obs.update(DT, theta, omega, 0.0)
    assert abs(theta) > 0.3
    assert obs.steps == 0
    assert obs.ground_angle_rad == 0.0


@pytest.mark.parametrize('bad', [
    {'theta_rad': math.nan}, {'omega_radps': math.inf}, {'torque_nm': math.nan},
    {'dt_s': math.nan}, {'dt_s': 0.0}, {'dt_s': -1e-3}, {'dt_s': 1.0}, {'theta_rad': None},
])
def test_a_bad_input_holds_the_estimate_and_says_why(bad):
    obs, _ = _simulate(_ramp(0.3), _no_push, duration_s=1.0)
    before = (obs.ground_angle_rad, obs.body_angle_rad, obs.body_rate_radps, obs.moving)
    args = {'dt_s': DT, 'theta_rad': -0.3, 'omega_radps': 0.0, 'torque_nm': 0.0} | bad
    assert obs.update(**args) is False
    assert obs.fault is not None and 'estimate held' in obs.fault
    assert (obs.ground_angle_rad, obs.body_angle_rad, obs.body_rate_radps,
            obs.moving) == before
    # the next good sample goes on from there
    assert obs.update(DT, -0.3, 0.0, 0.0) is True
    assert obs.fault is None
    assert obs.ground_angle_rad == before[0]


@pytest.mark.parametrize('kwargs', [
    {'viscous_nms_per_rad': -0.1}, {'viscous_nms_per_rad': math.nan},
    {'coulomb_nm': -1.0}, {'rate_jump_radps': 0.0}, {'settle_radps': -1.0},
    {'settle_fraction': 1.0}, {'settle_fraction': -0.1},
    {'settle_cycles': 0}, {'settle_cycles': 1.5}, {'max_open_loop_s': 0.0},
    {'max_dt_s': math.inf}, {'quiet_s': -0.1}, {'quiet_s': math.nan},
])
def test_bad_parameters_are_refused(kwargs):
    args = {'params': PARAMS, 'viscous_nms_per_rad': VISCOUS} | kwargs
    with pytest.raises(ValueError):
        GroundObserver(**args)


def test_params_must_be_a_model():
    with pytest.raises(ValueError, match='PlaneParams'):
        GroundObserver(object(), VISCOUS)  # type: ignore[arg-type]


def test_reset_forgets_the_step():
    obs, _ = _simulate(_ramp(0.3), _no_push, duration_s=1.0)
    obs.reset()
    assert (obs.ground_angle_rad, obs.steps, obs.moving) == (0.0, 0, False)
    assert obs.update(DT, 0.01, 0.0, 0.0)
    assert obs.body_angle_rad == 0.01


@pytest.mark.parametrize('alpha_rad', [0.1, 0.3, -0.45])
def test_the_upright_cop_is_the_models_on_that_slope(alpha_rad):
    # the model's reactions of a body at rest upright in space (ankle at -alpha, no torque)
    plant = PlanePlant(PARAMS, PlaneState(-alpha_rad, 0.0))
    forces = plant.forces(0.0, alpha_rad, 0.0, 0.0)
    total = forces.heel_n + forces.toe_n
    cop = PARAMS.foot_half_length_m * (forces.toe_n - forces.heel_n) / total
    assert upright_cop_m(PARAMS, alpha_rad, total) == pytest.approx(cop, rel=1e-9)
    assert upright_cop_m(PARAMS, alpha_rad, 0.0) == 0.0
