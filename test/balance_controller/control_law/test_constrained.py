"""The constrained law's bounds, its anti-windup, the stability margin and the no-tip bounds."""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law import BalanceController, BalanceLaw, LawKind
from balance_controller.control_law.constrained import (
    MARGIN_LABELS,
    CopLever,
    MarginConfig,
    margin_values,
    no_tip_push_n,
    no_tip_step_rad,
    plane_margin,
)
from biped_common.model import PlaneParams
from biped_common.model.dynamics import flat_constants, flat_dynamics, model_constants

PARAMS = PlaneParams(body_mass_kg=3.62, com_distance_m=0.15, body_inertia_kgm2=0.0987,
                     foot_mass_kg=0.5, foot_half_length_m=0.07, ankle_height_m=0.065)


@pytest.mark.parametrize(('theta', 'omega', 'fz', 'margin'),
                         [(0.0, 0.0, 40.0, 0.0), (0.1, -0.5, 38.0, 0.01),
                          (-0.2, 1.5, 42.0, 0.02)])
def test_bounds_put_the_implied_cop_on_the_shrunk_edges(theta, omega, fz, margin):
    lever = CopLever.of(PARAMS)
    lo, hi = lever.bounds(theta, omega, fz, margin)
    assert lo < hi
    reach = PARAMS.foot_half_length_m - margin
    # tau > 0 tips the body to the toe and pushes the CoP to the heel
    assert lever.implied_cop_m(hi, theta, omega, fz) == pytest.approx(-reach, abs=1e-12)
    assert lever.implied_cop_m(lo, theta, omega, fz) == pytest.approx(reach, abs=1e-12)


def test_implied_cop_is_the_models_reactions_on_flat_ground():
    """P(tau) is the model's eq. (3)-(5) CoP: -(tau + h f_x) / F_z (no external load)."""
    lever = CopLever.of(PARAMS)
    k = flat_constants(model_constants(PARAMS))
    for theta, omega, tau in ((0.05, 0.3, 1.2), (-0.1, -1.0, -0.7)):
        _dd, diff, _total, _fx = flat_dynamics(math.sin(theta), math.cos(theta), omega, tau,
                                               0.0, 0.0, k)
        fz = 40.0
        expected = -PARAMS.foot_half_length_m * diff / fz  # P = l (F_T - F_H) / F_z
        assert lever.implied_cop_m(tau, theta, omega, fz) == pytest.approx(expected, rel=1e-12)


def test_anchored_bounds_move_the_measured_cop_by_the_models_slope():
    lever = CopLever.of(PARAMS)
    theta, fz, anchor, cop = 0.05, 40.0, 0.8, -0.02
    lo, hi = lever.anchored_bounds(theta, fz, 0.01, cop, anchor)
    a = 1.0 + lever.h_ml_over_i * math.cos(theta)
    assert cop - a * (hi - anchor) / fz == pytest.approx(-0.06)
    assert cop - a * (lo - anchor) / fz == pytest.approx(0.06)
    assert lever.anchored_bounds(theta, 0.0, 0.01, cop, anchor) == (0.0, 0.0)


def _law() -> BalanceLaw:
    return BalanceLaw(kind=LawKind.GC_COP, kd=0.001, kp=20.0, kf=90.0, torque_limit_nm=2.4,
                      integral_limit=1.0)


def test_bounded_update_never_leaves_the_bounds_and_stops_the_integral():
    """On the bound, the integral tracks it (kf z = the bound at theta 0): no wind-up."""
    ctrl = BalanceController(_law(), PARAMS)
    free = BalanceController(_law(), PARAMS)
    bounds = (-0.5, 0.5)
    taus = []
    for _ in range(2000):  # a CoP error held for 2 s pushes the torque up
        taus.append(ctrl.update(0.001, 0.0, 0.0, cop_m=-0.03, bounds=bounds))
        free.update(0.001, 0.0, 0.0, cop_m=-0.03)
    assert max(taus) == pytest.approx(0.5)
    assert all(-0.5 <= t <= 0.5 for t in taus)
    assert ctrl.bound_active
    # the integral stopped where kf z = 0.5 (theta = 0: the law's torque is kf z)
    assert ctrl.integral == pytest.approx(0.5 / 90.0, rel=1e-9)
    assert free.integral == pytest.approx(2.4 / 90.0)  # the paper law: its torque limit
    assert free.integral > 4 * ctrl.integral
    # the error reverses: the torque leaves the bound at once, continuously
    first = ctrl.update(0.001, 0.0, 0.0, cop_m=0.03, bounds=bounds)
    assert 0.5 - first == pytest.approx(90.0 * 0.03 * 0.001, rel=1e-9)
    assert not ctrl.bound_active


def test_bound_entry_and_exit_are_continuous_when_the_bound_moves():
    """A bound sweeping across the torque: the torque never steps more than the bound moves.

    The integral tracks the bound on the way down (back-calculation), so when the bound
    moves back up the torque stays where the bound left it: the law keeps what it accepted.
    """
    ctrl = BalanceController(_law(), PARAMS)
    ctrl.reset(0.01)  # kf z = 0.9 N·m
    prev = ctrl.torque_nm(0.0, 0.0)
    for k in range(400):
        hi = 1.5 - 0.005 * k if k < 200 else 0.5 + 0.005 * (k - 200)
        tau = ctrl.update(0.001, 0.0, 0.0, cop_m=0.0, bounds=(-2.0, hi))
        assert abs(tau - prev) <= 0.005 + 1e-12
        prev = tau
    assert prev == pytest.approx(0.5, abs=1e-9)
    assert ctrl.integral == pytest.approx(0.5 / 90.0, rel=1e-9)


def test_on_the_bound_the_integral_tracks_so_the_law_equals_the_bounded_torque():
    """The PD's excess beyond the bound goes into the integral; leaving is bumpless."""
    law = _law()
    ctrl = BalanceController(law, PARAMS)
    theta, omega, cop = -0.1, 0.0, 0.0  # the ankle 0.1 rad off: the PD asks for ~2.5 N·m
    free = ctrl.torque_nm(theta, omega)
    assert free > 1.0
    for k in range(50):
        tau = ctrl.update(0.001, theta, omega, cop_m=cop, bounds=(-1.0, 1.0))
        assert tau == pytest.approx(1.0)
        # entered on the first cycle; then the law sits on the bound without pushing past
        assert ctrl.bound_active == (k == 0)
        # the law's own (unbounded) torque is the bounded one: nothing wound up
        assert ctrl.torque_nm(theta, omega) == pytest.approx(1.0, abs=1e-12)
    # the bound opens: the torque goes on from 1.0 by the one cycle's K_f e dt only
    ctrl_e = 0.01  # CoP 10 mm behind P_d: K_f e dt = 0.0009 N·m
    tau = ctrl.update(0.001, theta, omega, cop_m=-ctrl_e, bounds=(-2.4, 2.4))
    assert not ctrl.bound_active
    assert tau - 1.0 == pytest.approx(90.0 * ctrl_e * 0.001, rel=1e-9)
    # conditional integration (the old rule) would have kept the PD's excess instead
    assert free - tau > 1.0


def test_tracking_waits_for_a_valid_dt():
    """A bad dt never advances the integral, not even by tracking (`dt_fault`)."""
    ctrl = BalanceController(_law(), PARAMS)
    ctrl.update(0.0, -0.1, 0.0, cop_m=0.0, bounds=(-1.0, 1.0))
    assert ctrl.dt_fault is not None
    assert ctrl.integral == 0.0
    assert ctrl.last_torque_nm == pytest.approx(1.0)


def test_without_bounds_the_update_is_the_papers_law_unchanged():
    a = BalanceController(_law(), PARAMS)
    b = BalanceController(_law(), PARAMS)
    for k in range(500):
        cop = 0.02 * math.sin(k * 0.01)
        assert a.update(0.001, 0.01, 0.0, cop_m=cop) == b.update(0.001, 0.01, 0.0, cop_m=cop,
                                                                 bounds=None)
    assert a.integral == b.integral


def test_margin_warns_near_the_edge_and_near_the_no_tip_bound():
    lever = CopLever.of(PARAMS)
    cfg = MarginConfig(0.2, 0.2)
    calm = plane_margin(lever, cfg, 0.0, 0.0, 0.0, 40.0, 0.0, True)
    assert not calm.warning
    assert calm.edge_distance_m == pytest.approx(0.07)
    assert calm.headroom_nm == pytest.approx(calm.bound_nm)
    near_edge = plane_margin(lever, cfg, -0.06, 0.0, 0.0, 40.0, 0.0, True)
    assert near_edge.warning and near_edge.edge_distance_m == pytest.approx(0.01)
    # a torque that will push the CoP past 80 % of the heel side
    hot = plane_margin(lever, cfg, 0.0, 0.9 * calm.bound_nm, 0.0, 40.0, 0.0, True)
    assert hot.warning and hot.headroom_nm == pytest.approx(0.1 * calm.bound_nm)
    invalid = plane_margin(lever, cfg, 0.0, 0.0, 0.0, 40.0, 0.0, False)
    assert not invalid.warning and math.isnan(invalid.edge_distance_m)
    values = margin_values(hot, calm)
    assert len(values) == len(MARGIN_LABELS) == 8
    assert values[3] == 1.0 and values[7] == 0.0


@pytest.mark.parametrize('value', [-0.1, 1.0, math.nan, 'x', True])
def test_margin_config_refuses_bad_fractions(value):
    with pytest.raises(ValueError, match='warn_edge_fraction'):
        MarginConfig(warn_edge_fraction=value)


def test_no_tip_bounds_of_the_model():
    fz = PARAMS.total_weight_n
    assert math.sin(no_tip_step_rad(PARAMS)) * PARAMS.gravity_moment_nm == pytest.approx(
        fz * 0.07)
    assert no_tip_push_n(PARAMS) == pytest.approx(fz * 0.07 / (0.15 + 0.065))
    assert no_tip_step_rad(PARAMS, force_z_n=1000.0) == pytest.approx(math.pi / 2)


def test_damping_gain_gives_the_ankle_loop_its_damping_ratio():
    from balance_controller.control_law.constrained import damping_gain_nms_per_rad

    kd = damping_gain_nms_per_rad(PARAMS, 20.0, 2.0)
    # I theta'' + kd theta' + kp theta: damping ratio kd / (2 sqrt(kp I))
    assert kd / (2.0 * math.sqrt(20.0 * PARAMS.body_inertia_kgm2)) == pytest.approx(2.0)
    assert kd == pytest.approx(5.62, abs=0.01)
    assert damping_gain_nms_per_rad(PARAMS, 0.0, 2.0) == 0.0
    assert damping_gain_nms_per_rad(PARAMS, 20.0, 0.0) == 0.0


def test_damped_rate_puts_the_added_damping_beyond_its_dead_band():
    from balance_controller.control_law.constrained import damped_rate_radps

    kd_law, kd_added, band = 0.001, 5.6, 0.2
    kd = kd_law + kd_added
    share = kd_added / kd

    def dead_zone(w):
        return 0.0 if abs(w) <= band else w - math.copysign(band, w)

    for w in (-3.0, -0.5, -0.2, -0.1, 0.0, 0.05, 0.2, 0.21, 1.0, 4.5):
        r = damped_rate_radps(w, share, band)
        # the law's damping term -kd r is the law's own on w plus the added one beyond the band
        assert kd * r == pytest.approx(kd_law * w + kd_added * dead_zone(w), abs=1e-12)
    # no added damping: the rate itself, bit for bit
    for w in (-1.234567, 0.0, 0.3, 7.0):
        assert damped_rate_radps(w, 0.0, band) == w
    # continuous at the band's edges
    eps = 1e-9
    for edge in (band, -band):
        assert damped_rate_radps(edge + eps, share, band) == pytest.approx(
            damped_rate_radps(edge - eps, share, band), abs=1e-8)
    # no band: the whole damping on the rate
    assert damped_rate_radps(0.1, share, 0.0) == 0.1
