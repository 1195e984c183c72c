"""simulate(): summary keys and definitions, series, options, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balance_controller.control_law import BalanceLaw, cop_gain_from_force_gain
from balance_controller.simulation import SUMMARY_KEYS, settling_time, simulate
from biped_common.model import Contact, PlaneParams, PlanePlant, PlaneState
from biped_common.model.loads import step_profile

P = PlaneParams()


def test_summary_has_exactly_the_issue_keys():
    s = simulate(P, BalanceLaw(), slope=0.1, duration_s=2.0).summary
    assert tuple(s) == SUMMARY_KEYS == (
        'final_theta', 'final_tau', 'final_fh_minus_ft', 'min_fh', 'min_ft', 'contact_lost',
        'contact_lost_time', 'settling_time', 'fell', 'fall_time', 'diverged')
    assert isinstance(s['contact_lost'], bool) and s['fell'] is False and s['fall_time'] is None
    assert all(isinstance(s[k], float) for k in SUMMARY_KEYS[:5])


def test_series_are_consistent_with_the_summary_and_decimation():
    full = simulate(P, BalanceLaw(), slope=0.1, duration_s=3.0)
    assert full.time_s.shape == (3001,) and full.time_s[-1] == pytest.approx(3.0)
    assert full.summary['final_theta'] == full.theta_rad[-1]
    assert full.summary['min_fh'] == pytest.approx(full.heel_n.min())
    assert full.summary['final_fh_minus_ft'] == pytest.approx(full.heel_n[-1] - full.toe_n[-1])
    dec = simulate(P, BalanceLaw(), slope=0.1, duration_s=3.0, record_every=100)
    assert dec.time_s.shape == (31,)
    assert np.array_equal(dec.theta_rad, full.theta_rad[::100])
    assert dec.summary == full.summary          # the summary always uses every step


def test_the_integral_is_the_ode_state_of_the_force_error():
    r = simulate(P, BalanceLaw(), slope=0.1, duration_s=2.0)
    integral = np.concatenate([[0.0], np.cumsum(
        0.5 * ((r.heel_n - r.toe_n)[1:] + (r.heel_n - r.toe_n)[:-1]) * np.diff(r.time_s))])
    assert np.allclose(r.integral, integral, atol=1e-4)
    # The torque is the law's at each sample.
    law_tau = (-1.25 * r.dtheta_radps - 6.0 * r.theta_rad + 0.075 * r.integral
               - P.gravity_moment_nm * np.sin(r.theta_rad))
    assert np.allclose(r.tau_nm, law_tau, atol=1e-12)


def test_single_run_equals_the_plant_stepped_with_the_same_torque_when_kf_is_0():
    # With Kf = 0 the law is a static state feedback; evaluating it at each RK4 stage
    # (simulate) differs from holding it over the step (plant) by O(dt): compare both.
    r = simulate(P, BalanceLaw(kf=0.0), slope=0.1, duration_s=1.0)
    plant = PlanePlant(P)
    for _ in range(1000):
        s = plant.state
        tau = -1.25 * s.dtheta_radps - 6.0 * s.theta_rad - P.gravity_moment_nm * math.sin(
            s.theta_rad)
        plant.step(tau, 0.001, ground_tilt_rad=0.1)
    assert plant.state.theta_rad == pytest.approx(r.summary['final_theta'], abs=5e-4)


def test_settling_band_definition():
    t = np.linspace(0.0, 1.0, 11)
    theta = np.array([0.0, -0.05, -0.09, -0.097, -0.1, -0.1, -0.1, -0.1, -0.1, -0.1, -0.1])
    # 2 % of |target - theta0| = 0.002: first inside from t = 0.4 s on.
    assert settling_time(t, theta, -0.1) == pytest.approx(0.4)
    assert settling_time(t, theta, -0.1, fraction=0.05) == pytest.approx(0.3)
    theta[-1] = -0.05
    assert settling_time(t, theta, -0.1) is None
    assert settling_time(t, theta, math.nan) is None


def test_settling_and_contact_loss_are_reported():
    s = simulate(P, BalanceLaw(), slope=step_profile(0.25, 1.0)).summary
    assert s['contact_lost'] and s['contact_lost_time'] == pytest.approx(1.208, abs=0.01)
    assert s['settling_time'] is None            # it fell
    s = simulate(P, BalanceLaw(), slope=0.1).summary
    assert s['contact_lost'] is False and s['contact_lost_time'] is None
    assert 2.5 < s['settling_time'] < 3.5


def test_cop_law_20_with_converted_gain_matches_law_2_and_pd_moves_the_cop():
    kf_cop = cop_gain_from_force_gain(0.075, P)
    a = simulate(P, BalanceLaw(kf=0.075), slope=0.1, duration_s=5.0)
    b = simulate(P, BalanceLaw(kind='gc-cop', kf=kf_cop), slope=0.1, duration_s=5.0)
    # Same law while F_H + F_T stays at the weight (it varies a little with the motion).
    assert np.max(np.abs(a.theta_rad - b.theta_rad)) < 2e-3
    c = simulate(P, BalanceLaw(kind='gc-cop', kf=kf_cop, pd_m=0.01), slope=0.1)
    cop = 0.06 * (c.toe_n[-1] - c.heel_n[-1]) / (c.toe_n[-1] + c.heel_n[-1])
    assert cop == pytest.approx(0.01, abs=1e-5)
    assert c.summary['final_theta'] == pytest.approx(c.stationary_angle_rad, abs=1e-4)


def test_setpoint_law_19_and_ankle_height():
    law = BalanceLaw(fd_n=5.0)
    r = simulate(P, law, slope=0.1)
    assert r.summary['final_fh_minus_ft'] == pytest.approx(5.0, abs=1e-3)
    assert r.summary['final_theta'] == pytest.approx(r.stationary_angle_rad, abs=1e-5)
    robot = PlaneParams(ankle_height_m=0.065)
    r = simulate(robot, BalanceLaw(), slope=0.11)
    assert r.summary['final_theta'] == pytest.approx(-0.156, abs=0.002)   # Sec. 4.2
    assert r.summary['final_fh_minus_ft'] == pytest.approx(0.0, abs=1e-3)


def test_torque_saturation_and_anti_windup_options():
    free = simulate(P, BalanceLaw(), slope=0.1, duration_s=3.0)
    assert np.abs(free.tau_nm).max() > 0.3
    sat = simulate(P, BalanceLaw(torque_limit_nm=0.3), slope=0.1, duration_s=3.0)
    assert np.abs(sat.tau_nm).max() <= 0.3 + 1e-12
    bounded = simulate(P, BalanceLaw(integral_limit=10.0), slope=0.1, duration_s=3.0)
    assert np.abs(bounded.integral).max() <= 10.0 + 0.05


def test_initial_state_and_pivoting_start():
    r = simulate(P, BalanceLaw(), initial_state=PlaneState(0.0, 0.0, 0.01, -0.1,
                                                           Contact.ON_TOE), duration_s=1.0)
    assert r.contact[0] == Contact.ON_TOE
    assert r.contact[-1] == Contact.FLAT        # it landed
    assert not r.fell


@pytest.mark.parametrize(
    ('kwargs', 'words'),
    [
        ({'dt_s': 0.0}, r'dt_s must be in \(0, 0.1\]'),
        ({'dt_s': math.nan}, r'dt_s must be in \(0, 0.1\]'),
        ({'duration_s': -1.0}, r'duration_s must be in \(0, 3600\]'),
        ({'duration_s': 1e-5}, 'shorter than one step'),
        ({'record_every': 0}, 'record_every must be an int >= 1'),
        ({'slope': math.nan}, 'slope must be finite'),
        ({'slope': [(1.0, 0.1), (0.0, 0.2)]}, 'must be sorted'),
        ({'push_x': 'strong'}, 'push_x must be a number'),
        ({'initial_integral': math.inf}, 'initial_integral must be finite'),
        ({'initial_state': (0.0, 0.0)}, 'initial_state must be a PlaneState'),
    ],
)
def test_bad_simulate_input(kwargs, words):
    with pytest.raises(ValueError, match=words):
        simulate(P, BalanceLaw(), **kwargs)


def test_bad_params_or_law_type():
    with pytest.raises(ValueError, match='params must be a PlaneParams'):
        simulate({'M': 4}, BalanceLaw())
    with pytest.raises(ValueError, match='law must be a BalanceLaw'):
        simulate(P, 'gc')


@pytest.mark.parametrize('theta_d', [-0.05, 0.08])
def test_theta_d_does_not_change_the_stationary_state(theta_d):
    # Sec. 2.2: theta_d "does not influence the stationary state" (the integral absorbs it).
    base = simulate(P, BalanceLaw(), slope=0.1).summary
    moved = simulate(P, BalanceLaw(theta_d_rad=theta_d), slope=0.1).summary
    assert moved['final_theta'] == pytest.approx(base['final_theta'], abs=1e-5)
    assert moved['final_tau'] == pytest.approx(0.0, abs=1e-4)
    # ... but without the integral (Kf = 0) it does.
    a = simulate(P, BalanceLaw(kf=0.0), slope=0.1).summary['final_theta']
    b = simulate(P, BalanceLaw(kf=0.0, theta_d_rad=theta_d), slope=0.1).summary['final_theta']
    assert abs(a - b) > 0.01


def test_a_fall_is_in_the_summary_and_counts_as_a_contact_loss():
    # Fall limit at 0.05 rad: the body passes it while both edges still push (F_H, F_T > 0),
    # so before the fix the summary said contact_lost False and did not mention the fall.
    params = PlaneParams(bilateral_contact=True, fall_body_angle_rad=0.05)
    r = simulate(params, BalanceLaw(), slope=0.1, duration_s=3.0)
    s = r.summary
    assert r.fell and s['fell'] is True and s['fall_time'] == r.fall_time_s == 0.239
    assert s['min_fh'] > 0.0 and s['min_ft'] > 0.0
    assert s['contact_lost'] is True and s['contact_lost_time'] == s['fall_time']
    assert s['settling_time'] is None


def test_a_lift_before_the_fall_keeps_the_earlier_contact_loss_time():
    r = simulate(P, BalanceLaw(kf=0.3), slope=0.1, duration_s=6.0)
    s = r.summary
    assert s['fell'] is True and s['contact_lost'] is True
    assert s['contact_lost_time'] < s['fall_time']
    assert s['diverged'] is False           # a real fall is not a divergence


def test_a_non_finite_state_ends_the_run_as_diverged_never_settled():
    # theta_d = 1e300: the torque overflows, the state turns NaN in the first step. Before,
    # the run went on as NaN (never "fallen") and NaN counted as inside the settling band.
    r = simulate(P, BalanceLaw(theta_d_rad=1e300), slope=0.1, duration_s=1.0)
    s = r.summary
    assert r.diverged and s['diverged'] is True
    assert s['fell'] is True and s['fall_time'] == r.fall_time_s == 0.001
    assert s['settling_time'] is None and s['contact_lost'] is True
    assert math.isnan(s['final_theta'])
    assert np.all(r.contact[1:] == Contact.FALLEN)
    ok = simulate(P, BalanceLaw(), slope=0.1, duration_s=1.0).summary
    assert ok['diverged'] is False


def test_settling_band_never_contains_nan():
    t = np.arange(5) * 0.1
    assert settling_time(t, np.array([0.0, -0.1, -0.1, -0.1, math.nan]), -0.1) is None
    assert settling_time(t, np.array([0.0, math.nan, -0.1, -0.1, -0.1]), -0.1) == 0.2


@pytest.mark.parametrize(('theta_d', 'omega'), [(1e50, 0.0), (0.0, 1.7e308)])
def test_blow_ups_and_infinite_stages_are_diverged_not_errors(theta_d, omega):
    # theta_d 1e50: the angle jumps to ~1e180 rad in one step (finite, past pi: diverged,
    # not a fall); omega 1.7e308: a stage angle is -inf and math.sin raised ValueError.
    r = simulate(P, BalanceLaw(theta_d_rad=theta_d), initial_state=PlaneState(0.0, omega),
                 duration_s=0.1)
    assert r.diverged and r.fell and r.summary['settling_time'] is None
