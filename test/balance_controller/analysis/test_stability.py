"""Tests of the equilibrium, linearisation, Routh-Hurwitz verdict and gain margin."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balance_controller.analysis import (
    Load,
    LoopGains,
    analyze,
    analyze_law,
    characteristic_polynomial,
    equilibrium,
    gain_margin,
    linearized_matrix,
    loop_from_law,
    open_loop_h,
    routh_hurwitz_stable,
)
from balance_controller.control_law.laws import BalanceLaw, cop_gain_from_force_gain
from biped_common.model.params import PlaneParams

TABLE1 = LoopGains(kd=1.25, kp=6.0, kf=0.075)


def _closed_loop_rhs(params, gains, load, rho, x):
    """(dtheta, ddtheta, dtau_f) of eqs. 3-5 (written out here) under law (1)/(2)/(22)."""
    theta, omega, tau_f = x
    mass, length, g = params.body_mass_kg, params.com_distance_m, params.gravity_mps2
    half, foot = params.foot_half_length_m, params.foot_mass_kg
    fx, fy = load.forces_n(params)
    tau = (
        -gains.kd * omega
        + gains.kp * (gains.theta_d_rad - theta)
        + gains.kf * tau_f
        - rho * gains.compensation_nm(params) * math.sin(theta - gains.dalpha_rad)
    )
    ddtheta = (
        mass * g * length * math.sin(theta)
        + fx * length * math.cos(theta)
        - fy * length * math.sin(theta)
        + tau
    ) / params.body_inertia_kgm2  # (3)
    f_y = (
        -mass * length * ddtheta * math.sin(theta)
        - mass * length * omega**2 * math.cos(theta)
        + mass * g
        - fy
    )  # (4)
    toe = -tau / (2 * half) + 0.5 * foot * g + 0.5 * f_y  # (5)
    heel = tau / (2 * half) + 0.5 * foot * g + 0.5 * f_y
    return np.array([omega, ddtheta, heel - toe - gains.fd_n])


@pytest.mark.parametrize('rho', [0.0, 1.0])
@pytest.mark.parametrize('alpha', [0.0, 0.1, -0.25])
@pytest.mark.parametrize('dalpha', [0.0, -0.1])
def test_equilibrium_is_a_rest_point_of_the_model(rho, alpha, dalpha):
    params = PlaneParams()
    gains = LoopGains(kd=1.25, kp=6.0, kf=0.075, theta_d_rad=0.03, dalpha_rad=dalpha)
    load = Load(ground_tilt_rad=alpha)
    eq = equilibrium(params, gains, load, rho)
    assert eq.theta_rad == pytest.approx(-alpha, abs=1e-12)
    rhs = _closed_loop_rhs(params, gains, load, rho, (eq.theta_rad, 0.0, eq.tau_f_ns))
    np.testing.assert_allclose(rhs, 0.0, atol=1e-9)


@pytest.mark.parametrize('rho', [0.0, 1.0])
@pytest.mark.parametrize(('dalpha', 'fd', 'g_nm'), [(0.0, 0.0, None), (0.08, 3.0, 5.0)])
def test_linearized_matrix_is_the_jacobian_of_the_model(rho, dalpha, fd, g_nm):
    params = PlaneParams(body_inertia_kgm2=0.2)
    gains = LoopGains(
        kd=0.9, kp=7.5, kf=0.11, theta_d_rad=-0.02, dalpha_rad=dalpha, fd_n=fd,
        gravity_moment_nm=g_nm,
    )
    load = Load(ground_tilt_rad=0.17, push_x_n=1.5, push_z_n=-2.0)
    eq = equilibrium(params, gains, load, rho)
    x0 = np.array([eq.theta_rad, 0.0, eq.tau_f_ns])
    np.testing.assert_allclose(_closed_loop_rhs(params, gains, load, rho, x0), 0.0, atol=1e-9)
    assert eq.torque_nm == pytest.approx(params.foot_half_length_m * fd)
    jac = np.empty((3, 3))
    step = 1e-6
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = step
        plus = _closed_loop_rhs(params, gains, load, rho, x0 + dx)
        minus = _closed_loop_rhs(params, gains, load, rho, x0 - dx)
        jac[:, j] = (plus - minus) / (2 * step)
    np.testing.assert_allclose(linearized_matrix(params, gains, load, rho), jac, atol=1e-5)


@pytest.mark.parametrize('rho', [0.0, 1.0])
def test_characteristic_polynomial_matches_the_matrix(rho):
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    coeffs = characteristic_polynomial(params, TABLE1, load, rho)
    from_matrix = np.poly(linearized_matrix(params, TABLE1, load, rho)) * coeffs[0]
    np.testing.assert_allclose(coeffs, from_matrix, rtol=1e-10, atol=1e-12)
    # (25) by hand, with Table 1 and the default I: p1 carries the factor l.
    inertia, half = params.body_inertia_kgm2, params.foot_half_length_m
    assert coeffs[0] == pytest.approx(inertia * half)
    assert coeffs[1] == pytest.approx(1.25 * half - 0.075 * inertia)
    mgl = params.gravity_moment_nm
    c_f = mgl * (math.cos(0.1) - 1.0)
    c_g = mgl * math.cos(0.1)
    assert coeffs[2] == pytest.approx((c_f + 6.0 - (1 - rho) * c_g) * half)
    assert coeffs[3] == pytest.approx(0.075 * (c_g - c_f))


def test_table1_verdicts_match_the_paper():
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    assert analyze(params, TABLE1, load, 1.0).routh_stable
    # Fig. 5: law (1) unstable at K_f = 0.05; Fig. 4: law (2) stable there.
    slow = LoopGains(kd=1.25, kp=6.0, kf=0.05)
    assert not analyze(params, slow, load, 0.0).routh_stable
    assert analyze(params, slow, load, 1.0).routh_stable


gain_values = st.tuples(
    st.floats(0.05, 5.0),  # kd
    st.floats(-5.0, 40.0),  # kp
    st.floats(0.001, 2.0),  # kf
    st.floats(-0.3, 0.3),  # alpha
    st.floats(0.09, 0.5),  # inertia
    st.sampled_from([0.0, 1.0]),
)


@settings(max_examples=150, deadline=None)
@given(gain_values)
def test_routh_verdict_and_gain_margin_sign_agree_with_eigenvalues(values):
    kd, kp, kf, alpha, inertia, rho = values
    params = PlaneParams(body_inertia_kgm2=inertia)
    gains = LoopGains(kd=kd, kp=kp, kf=kf)
    report = analyze(params, gains, Load(ground_tilt_rad=alpha), rho)
    max_real = max(re for re, _ in report.eigenvalues)
    if abs(max_real) < 1e-6 or abs(report.gain_margin) < 1e-6:
        return  # on the boundary: the verdicts are legitimately fragile
    assert report.routh_stable == (max_real < 0.0)
    assert (report.gain_margin > 0.0) == report.routh_stable


def test_abs_h_formula_30_equals_direct_evaluation_of_27():
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    for rho in (0.0, 1.0):
        margin = gain_margin(params, TABLE1, load, rho)
        h = open_loop_h(margin, 1j * margin.omega_0_radps)
        assert abs(h) == pytest.approx(margin.abs_h_omega_0, rel=1e-12)
        # omega_0 is the phase crossover: H(j w0) is real and negative (-180 deg).
        assert h.real < 0.0
        assert abs(h.imag) < 1e-12 * abs(h.real)


@pytest.mark.parametrize('rho', [0.0, 1.0])
def test_kf_critical_puts_a_root_pair_on_the_imaginary_axis_at_omega_0(rho):
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    gains = LoopGains(kd=1.25, kp=8.0, kf=0.075)
    margin = gain_margin(params, gains, load, rho)
    critical = LoopGains(kd=1.25, kp=8.0, kf=margin.kf_critical)
    roots = np.roots(characteristic_polynomial(params, critical, load, rho))
    on_axis = roots[np.argmax(roots.real)]
    assert abs(on_axis.real) < 1e-9
    assert abs(on_axis.imag) == pytest.approx(margin.omega_0_radps, rel=1e-9)
    assert analyze(params, gains, load, rho).gain_margin == pytest.approx(
        math.log10(margin.kf_critical / 0.075)
    )


def test_gain_margin_is_larger_with_gravity_compensation_on_a_grid():
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    for kd in (0.5, 1.25, 3.0):
        for kp in (6.5, 10.0, 28.2):
            for kf in (0.01, 0.075, 0.3):
                gains = LoopGains(kd=kd, kp=kp, kf=kf)
                with_gc = gain_margin(params, gains, load, 1.0).gain_margin
                without = gain_margin(params, gains, load, 0.0).gain_margin
                assert with_gc > without


def test_no_phase_crossover_means_unstable_for_every_kf():
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    gains = LoopGains(kd=1.25, kp=3.0, kf=0.01)  # law (1) with K_p < C_g - C_f
    margin = gain_margin(params, gains, load, 0.0)
    assert math.isnan(margin.omega_0_radps)
    assert margin.kf_critical == 0.0
    assert margin.gain_margin == -math.inf
    assert not analyze(params, gains, load, 0.0).routh_stable
    zero_kf = gain_margin(params, LoopGains(kd=1.25, kp=6.0, kf=0.0), load, 1.0)
    assert zero_kf.gain_margin == math.inf
    negative = gain_margin(params, LoopGains(kd=1.25, kp=6.0, kf=-0.1), load, 1.0)
    assert math.isnan(negative.gain_margin)


def test_report_is_json_friendly():
    report = analyze(PlaneParams(), TABLE1, Load(ground_tilt_rad=0.1), 1.0).to_dict()
    assert set(report) >= {
        'theta_eq', 'tau_f_eq', 'p3', 'p2', 'p1', 'p0', 'routh_stable',
        'omega_0', 'abs_h_omega_0', 'gain_margin', 'kf_critical',
    }
    assert isinstance(report['eigenvalues'], list)
    assert math.isnan(analyze(PlaneParams(), LoopGains(1.0, 6.0, 0.0), Load(), 1.0).tau_f_eq)


def test_analyze_law_maps_the_law_kinds():
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.1)
    for kind, rho in (('gc', 1.0), ('no-gc', 0.0)):
        law = BalanceLaw(kind=kind, kd=1.25, kp=6.0, kf=0.075)
        assert analyze_law(params, law, load) == analyze(params, TABLE1, load, rho)


def test_cop_law_is_the_force_law_with_kw_on_flat_ground():
    params = PlaneParams()
    flat = Load()
    kf_cop = cop_gain_from_force_gain(0.075, params)
    cop = analyze_law(params, BalanceLaw(kind='gc-cop', kd=1.25, kp=6.0, kf=kf_cop), flat)
    force = analyze(params, TABLE1, flat, 1.0)
    assert cop.gain_margin == pytest.approx(force.gain_margin)
    assert cop.kf_critical == pytest.approx(cop_gain_from_force_gain(force.kf_critical, params))
    # On a slope the normal force at rest is m g + M g cos(alpha): K_w grows.
    sloped = loop_from_law(BalanceLaw(kind='gc-cop', kf=kf_cop), params, Load(0.2))
    total = params.foot_mass_kg * 9.81 + params.body_mass_kg * 9.81 * math.cos(0.2)
    assert sloped.integral_scale == pytest.approx(params.foot_half_length_m / total)
    with pytest.raises(ValueError, match='P_d = 0'):
        analyze_law(params, BalanceLaw(kind='gc-cop', pd_m=0.01), flat)


@pytest.mark.parametrize(
    ('make', 'match'),
    [
        (lambda: LoopGains(kd=math.nan, kp=6.0, kf=0.1), 'kd'),
        (lambda: LoopGains(kd=1.0, kp=math.inf, kf=0.1), 'kp'),
        (lambda: Load(ground_tilt_rad=math.nan), 'ground_tilt_rad'),
        (lambda: analyze(PlaneParams(), TABLE1, Load(), 0.5), 'rho'),
        (lambda: analyze(object(), TABLE1, Load(), 1.0), 'PlaneParams'),
        (lambda: analyze(PlaneParams(ankle_height_m=0.065), TABLE1, Load(), 1.0), 'h = 0'),
        (lambda: equilibrium(PlaneParams(), LoopGains(1.0, 6.0, 0.0), Load(), 1.0), 'K_f = 0'),
        (lambda: routh_hurwitz_stable((1.0, 2.0, 3.0)), '4 coefficients'),
        (lambda: analyze_law(PlaneParams(), TABLE1, Load()), 'BalanceLaw'),
        (lambda: LoopGains(1.0, 6.0, 0.1, gravity_moment_nm=-1.0), 'gravity_moment_nm'),
        (lambda: routh_hurwitz_stable((0.0, 2.0, 3.0, 1.0)), 'p3'),
        (lambda: routh_hurwitz_stable((1.0, math.nan, 3.0, 1.0)), 'p2'),
    ],
)
def test_bad_input_raises_value_error_naming_the_problem(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize('kind, kf', [('gc', 0.075), ('no-gc', 0.05), ('gc-cop', 90.0)])
def test_printed_margin_fields_agree_in_the_laws_own_units(kind, kf):
    # The gain margin, |H(j w0)| and K_f,crit are all in the law's K_f units (CoP units for
    # gc-cop): -log10(K_f |H|) is the printed margin and K_f,crit = 1 / |H|.
    report = analyze_law(PlaneParams(), BalanceLaw(kind=kind, kf=kf), Load(ground_tilt_rad=0.1))
    assert report.gain_margin == pytest.approx(-math.log10(kf * report.abs_h_omega_0))
    assert report.kf_critical == pytest.approx(1.0 / report.abs_h_omega_0)
