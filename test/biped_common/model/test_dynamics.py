"""The equations of motion: eqs. (3)-(5) while flat, the pivot model, landing, eq. (12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_common.model import PlaneParams, PlanePlant, PlaneState, stationary_angle_rad
from biped_common.model.dynamics import (
    edge_forces,
    flat_constants,
    flat_dynamics,
    landing_omega,
    model_constants,
    pivot_dynamics,
)

RNG = np.random.default_rng(2017)


def paper_eqs_3_to_5(p: PlaneParams, theta, omega, tau, alpha):
    """Eqs. (3), (4), (5) (with the erratum of (6): tau / l), written out from the paper."""
    M, L, I, m, l, g = (p.body_mass_kg, p.com_distance_m, p.body_inertia_kgm2,  # noqa: N806, E741
                        p.foot_mass_kg, p.foot_half_length_m, p.gravity_mps2)
    fx = M * g * math.sin(alpha)          # eq. (21)
    fy = M * g * (1 - math.cos(alpha))
    dd = (M * g * L * math.sin(theta) + fx * L * math.cos(theta) - fy * L * math.sin(theta)
          + tau) / I                      # eq. (3)
    f_x = M * L * dd * math.cos(theta) - M * L * omega**2 * math.sin(theta) - fx
    f_y = -M * L * dd * math.sin(theta) - M * L * omega**2 * math.cos(theta) + M * g - fy
    ft = -tau / (2 * l) + m * g / 2 + f_y / 2      # eq. (5)
    fh = tau / (2 * l) + m * g / 2 + f_y / 2
    return dd, fh, ft, f_x


@pytest.mark.parametrize('seed', range(20))
def test_flat_model_equals_eqs_3_to_5(seed):
    rng = np.random.default_rng(seed)
    p = PlaneParams(body_inertia_kgm2=float(rng.uniform(0.09, 0.4)),
                    foot_mass_kg=float(rng.uniform(0.0, 1.0)), bilateral_contact=True)
    theta, omega, tau, alpha = rng.uniform(-0.4, 0.4), rng.uniform(-2, 2), rng.uniform(-3, 3), \
        rng.uniform(-0.3, 0.3)
    k = model_constants(p)
    fx = p.body_mass_kg * p.gravity_mps2 * math.sin(alpha)
    fy = p.body_mass_kg * p.gravity_mps2 * (1 - math.cos(alpha))
    dd, diff, total, tan = flat_dynamics(math.sin(theta), math.cos(theta), omega, tau, fx, fy,
                                         flat_constants(k))
    heel, toe = edge_forces(diff, total)
    dd_ref, fh_ref, ft_ref, fx_ref = paper_eqs_3_to_5(p, theta, omega, tau, alpha)
    assert dd == pytest.approx(dd_ref, abs=1e-12, rel=1e-12)
    assert heel == pytest.approx(fh_ref, abs=1e-12)
    assert toe == pytest.approx(ft_ref, abs=1e-12)
    assert tan == pytest.approx(fx_ref, abs=1e-12)
    # The plant reports the same reactions (bilateral: no lift-off even if negative).
    plant = PlanePlant(p, PlaneState(theta, omega))
    f = plant.forces(tau, ground_tilt_rad=alpha)
    assert (f.heel_n, f.toe_n) == pytest.approx((fh_ref, ft_ref), abs=1e-12)


def test_plant_step_is_rk4_of_eq_3():
    p = PlaneParams()
    theta, omega, tau, alpha, h = 0.05, -0.3, 0.4, 0.1, 0.001

    def f(th, om):
        return om, paper_eqs_3_to_5(p, th, om, tau, alpha)[0]

    k1 = f(theta, omega)
    k2 = f(theta + h / 2 * k1[0], omega + h / 2 * k1[1])
    k3 = f(theta + h / 2 * k2[0], omega + h / 2 * k2[1])
    k4 = f(theta + h * k3[0], omega + h * k3[1])
    th_ref = theta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    om_ref = omega + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    plant = PlanePlant(p, PlaneState(theta, omega))
    forces = plant.step(tau, h, ground_tilt_rad=alpha)
    assert plant.state.theta_rad == pytest.approx(th_ref, abs=1e-14)
    assert plant.state.dtheta_radps == pytest.approx(om_ref, abs=1e-12)
    ref = paper_eqs_3_to_5(p, th_ref, om_ref, tau, alpha)
    assert (forces.heel_n, forces.toe_n) == pytest.approx(ref[1:3], abs=1e-9)


def test_ankle_height_enters_the_foot_moment_balance():
    p = PlaneParams(ankle_height_m=0.065)
    k = model_constants(p)
    theta, omega, tau, fx, fy = 0.1, 0.5, 0.7, 3.0, 0.4
    dd, diff, total, tan = flat_dynamics(math.sin(theta), math.cos(theta), omega, tau, fx, fy,
                                         flat_constants(k))
    heel, toe = edge_forces(diff, total)
    l, h = p.foot_half_length_m, p.ankle_height_m  # noqa: E741
    # Foot at rest: forces (heel, toe up; friction tan along +x at the sole; the body's
    # reaction -f at the ankle; -tau) balance; moments about the ankle vanish.
    f_x = tan
    assert l * heel - l * toe - h * tan - tau == pytest.approx(0.0, abs=1e-12)
    f_y = p.body_mass_kg * p.gravity_mps2 - p.body_mass_kg * p.com_distance_m * (
        dd * math.sin(theta) + omega**2 * math.cos(theta)) - fy
    assert heel + toe == pytest.approx(p.foot_mass_kg * p.gravity_mps2 + f_y, abs=1e-12)
    assert f_x == pytest.approx(p.body_mass_kg * p.com_distance_m * (
        dd * math.cos(theta) - omega**2 * math.sin(theta)) - fx, abs=1e-12)
    # With h = 0 the same state gives eq. (6) with the erratum: F_H - F_T = tau / l.
    d0 = flat_dynamics(math.sin(theta), math.cos(theta), omega, tau, fx, fy,
                       flat_constants(model_constants(PlaneParams())))[1]
    assert d0 == pytest.approx(tau / l, abs=1e-12)


def _pivot_energy(p, theta, omega, phi, dphi, pivot_x, fx, fy):
    """Kinetic + potential energy of the pivoting model, computed from positions."""
    M, L, I, m = p.body_mass_kg, p.com_distance_m, p.body_inertia_kgm2, p.foot_mass_kg  # noqa: N806, E741
    h, zc, g = p.ankle_height_m, p.foot_com_height_m, p.gravity_mps2
    beta, dbeta = theta + phi, omega + dphi

    def rot(x, z):
        return x * math.cos(phi) + z * math.sin(phi), -x * math.sin(phi) + z * math.cos(phi)

    ux, uz = rot(-pivot_x, h)
    wx, wz = rot(-pivot_x, zc)
    bx, bz = L * math.sin(beta), L * math.cos(beta)
    vb = (dphi * uz + dbeta * bz, -dphi * ux - dbeta * bx)
    vc = (dphi * wz, -dphi * wx)
    kinetic = (0.5 * M * (vb[0] ** 2 + vb[1] ** 2) + 0.5 * (I - M * L**2) * dbeta**2
               + 0.5 * m * (vc[0] ** 2 + vc[1] ** 2)
               + 0.5 * p.foot_inertia_about_com_kgm2 * dphi**2)
    potential = -(fx * (pivot_x + ux + bx) + (fy - M * g) * (uz + bz)) + m * g * wz
    return kinetic + potential


@pytest.mark.parametrize(('pivot_sign', 'h'), [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.065),
                                               (-1.0, 0.065)])
def test_pivot_dynamics_conserve_energy(pivot_sign, h):
    """Independent check of the Lagrangian model: no torque, no damping -> energy constant."""
    p = PlaneParams(ankle_height_m=h, foot_com_height_m=h / 2, foot_mass_kg=0.3)
    k = model_constants(p)
    pivot_x = pivot_sign * p.foot_half_length_m
    fx, fy = 2.0, 0.5
    x = np.array([0.2 * pivot_sign, -0.3, 0.05 * pivot_sign, 0.4 * pivot_sign])

    def rates(x):
        th, om, ph, dp = x
        dd, ddp, _, _ = pivot_dynamics(math.sin(th), math.cos(th), math.sin(ph), math.cos(ph),
                                       om, dp, 0.0, fx, fy, pivot_x, k)
        return np.array([om, dd, dp, ddp])

    e0 = _pivot_energy(p, *x, pivot_x, fx, fy)
    dt = 1e-4
    for _ in range(1500):
        k1 = rates(x)
        k2 = rates(x + dt / 2 * k1)
        k3 = rates(x + dt / 2 * k2)
        k4 = rates(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    e1 = _pivot_energy(p, *x, pivot_x, fx, fy)
    assert abs(x[2]) > 0.01  # it really moved about the pivot
    assert e1 == pytest.approx(e0, abs=1e-9)


@pytest.mark.parametrize('h', [0.0, 0.065])
def test_pivot_starts_continuously_from_the_flat_threshold(h):
    """The flat and pivot models join without a jump at the lift-off threshold.

    At the torque that makes F_H = 0 while flat, the toe pivot has phi'' = 0 and the same
    toe force and body acceleration.
    """
    p = PlaneParams(ankle_height_m=h)
    k = model_constants(p)
    theta, omega, fx, fy = 0.05, 0.3, 1.0, 0.1
    s, c = math.sin(theta), math.cos(theta)

    def heel_at(tau):
        return edge_forces(*flat_dynamics(s, c, omega, tau, fx, fy, flat_constants(k))[1:3])[0]

    # heel is affine in tau: solve heel(tau) = 0.
    h0, h1 = heel_at(0.0), heel_at(1.0)
    tau = -h0 / (h1 - h0)
    dd_flat, diff, total, _ = flat_dynamics(s, c, omega, tau, fx, fy, flat_constants(k))
    heel, toe = edge_forces(diff, total)
    assert heel == pytest.approx(0.0, abs=1e-10)
    dd, ddphi, normal, _ = pivot_dynamics(s, c, 0.0, 1.0, omega, 0.0, tau, fx, fy,
                                          p.foot_half_length_m, k)
    assert ddphi == pytest.approx(0.0, abs=1e-9)
    assert dd == pytest.approx(dd_flat, abs=1e-9)
    assert normal == pytest.approx(toe, abs=1e-9)
    # A little more negative torque (less heel force) lifts the heel: phi'' > 0 on the toe.
    assert pivot_dynamics(s, c, 0.0, 1.0, omega, 0.0, tau - 0.1, fx, fy,
                          p.foot_half_length_m, k)[1] > 0.0


def test_landing_conserves_body_angular_momentum_and_loses_energy():
    p = PlaneParams(ankle_height_m=0.065)
    k = model_constants(p)
    theta, omega, dphi = 0.1, 0.2, -0.8
    pivot_x = p.foot_half_length_m
    after = landing_omega(math.sin(theta), math.cos(theta), 0.0, 1.0, omega, dphi, pivot_x, k)
    e_before = _pivot_energy(p, theta, omega, 0.0, dphi, pivot_x, 0.0, 0.0)
    e_after = _pivot_energy(p, theta, after, 0.0, 0.0, pivot_x, 0.0, 0.0)
    assert e_after < e_before
    # Angular momentum of the body about the ankle: I beta' + M (b x v_ankle).
    M, L = p.body_mass_kg, p.com_distance_m  # noqa: N806
    ux, uz = -pivot_x, p.ankle_height_m
    bx, bz = L * math.sin(theta), L * math.cos(theta)
    before = p.body_inertia_kgm2 * (omega + dphi) + M * dphi * (bx * ux + bz * uz)
    assert p.body_inertia_kgm2 * after == pytest.approx(before, abs=1e-12)


def test_stationary_angle_is_minus_alpha_at_h_0_and_the_paper_value_at_65_mm():
    assert stationary_angle_rad(PlaneParams(), 0.1) == pytest.approx(-0.1, abs=1e-15)
    assert stationary_angle_rad(PlaneParams(), -0.25) == pytest.approx(0.25, abs=1e-15)
    # Sec. 4.2: 0.11 rad slope, 65 mm ankle height -> "expected displacement 0.156 rad".
    robot = PlaneParams(ankle_height_m=0.065)
    assert stationary_angle_rad(robot, 0.11) == pytest.approx(-0.156, abs=0.002)
    # A horizontal push only: tan(theta) = -F_x / (M g) (eq. 12).
    assert stationary_angle_rad(PlaneParams(), 0.0, push_x_n=5.0) == pytest.approx(
        -math.atan(5.0 / (4.0 * 9.81)))


@pytest.mark.parametrize(('h', 'fd'), [(0.0, 0.0), (0.065, 0.0), (0.065, 4.0), (0.0, -6.0)])
def test_stationary_angle_is_an_equilibrium_with_fh_minus_ft_at_setpoint(h, fd):
    p = PlaneParams(ankle_height_m=h)
    alpha = 0.12
    theta = stationary_angle_rad(p, alpha, fh_minus_ft_n=fd)
    fx = p.body_mass_kg * p.gravity_mps2 * math.sin(alpha)
    fy = p.body_mass_kg * p.gravity_mps2 * (1 - math.cos(alpha))
    tau = p.foot_half_length_m * fd + h * fx
    dd, diff, _, _ = flat_dynamics(math.sin(theta), math.cos(theta), 0.0, tau, fx, fy,
                                   flat_constants(model_constants(p)))
    assert dd == pytest.approx(0.0, abs=1e-12)
    assert diff == pytest.approx(fd, abs=1e-12)


def test_stationary_angle_errors():
    with pytest.raises(ValueError, match='ground_tilt_rad must be finite'):
        stationary_angle_rad(PlaneParams(), math.nan)
    with pytest.raises(ValueError, match='cancels the weight'):
        stationary_angle_rad(PlaneParams(), 0.0, push_z_n=100.0)
    with pytest.raises(ValueError, match='no stationary angle'):
        stationary_angle_rad(PlaneParams(), 0.0, fh_minus_ft_n=1000.0)
