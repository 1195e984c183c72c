"""BalanceController: the discrete-time core (measured dt, integral, options, bad input)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from balance_controller.control_law import (
    BalanceController,
    BalanceLaw,
    LawKind,
    cop_gain_from_force_gain,
)
from biped_common.model import Contact, PlaneParams, PlanePlant, stationary_angle_rad

P = PlaneParams()


def test_integral_uses_the_measured_dt():
    c = BalanceController(BalanceLaw(), P)
    c.update(0.001, 0.0, 0.0, heel_n=25.0, toe_n=15.0)     # e = 10 N over 1 ms
    c.update(0.0025, 0.0, 0.0, heel_n=15.0, toe_n=25.0)    # e = -10 N over 2.5 ms
    assert c.integral == pytest.approx(10.0 * 0.001 - 10.0 * 0.0025)
    tau = c.update(0.0005, 0.1, 0.2, heel_n=20.0, toe_n=20.0)
    expected = -1.25 * 0.2 + 6.0 * (0.0 - 0.1) + 0.075 * c.integral \
        - P.gravity_moment_nm * math.sin(0.1)
    assert tau == pytest.approx(expected, abs=1e-12)
    assert c.last_torque_nm == tau
    c.reset()
    assert c.integral == 0.0


def test_setpoint_law_19_integrates_fh_minus_ft_minus_fd():
    c = BalanceController(BalanceLaw(fd_n=4.0), P)
    c.update(0.01, 0.0, 0.0, heel_n=24.0, toe_n=20.0)
    assert c.integral == pytest.approx(0.0)
    assert c.last_error == 0.0


def test_cop_form_equals_force_form_with_the_kw_gain():
    force = BalanceController(BalanceLaw(kf=0.075), P)
    cop = BalanceController(BalanceLaw(kind='gc-cop', kf=cop_gain_from_force_gain(0.075, P)), P)
    total = P.total_weight_n
    for heel in (25.0, 18.0, 30.0):
        toe = total - heel
        a = force.update(0.001, 0.05, 0.1, heel_n=heel, toe_n=toe)
        b = cop.update(0.001, 0.05, 0.1, heel_n=heel, toe_n=toe)
        assert a == pytest.approx(b, abs=1e-12)
    # A measured CoP can be given directly.
    c = BalanceController(BalanceLaw(kind='gc-cop', kf=10.0, pd_m=0.01), P)
    c.update(0.002, 0.0, 0.0, cop_m=-0.01)
    assert c.integral == pytest.approx(0.02 * 0.002)


def test_unloaded_feet_hold_the_integral():
    c = BalanceController(BalanceLaw(), P, min_total_force_n=5.0)
    c.update(0.001, 0.0, 0.0, heel_n=3.0, toe_n=0.0)
    assert c.integral == 0.0


def test_torque_saturation_and_anti_windup():
    law = BalanceLaw(kf=1.0, torque_limit_nm=0.5, integral_limit=2.0)
    c = BalanceController(law, P)
    for _ in range(100):
        tau = c.update(0.01, 0.0, 0.0, heel_n=30.0, toe_n=10.0)   # e = +20 N
    assert tau == pytest.approx(0.5)
    assert c.saturated
    # Conditional integration: the integral stops where the torque reaches its limit
    # (kf * z = 0.5), well inside its own bound of 2; it does not wind up to 20 N s.
    assert c.integral == pytest.approx(0.5)
    # The error reversing unwinds at once (no stored excess).
    tau = c.update(0.01, 0.0, 0.0, heel_n=10.0, toe_n=30.0)
    assert tau == pytest.approx(0.5 - 0.2)
    assert not c.saturated
    # The integral bound alone clamps the integral.
    only_bound = BalanceController(BalanceLaw(kf=1.0, integral_limit=2.0), P)
    for _ in range(100):
        only_bound.update(0.01, 0.0, 0.0, heel_n=30.0, toe_n=10.0)
    assert only_bound.integral == pytest.approx(2.0)
    # Both options off (the default): the paper's law, the integral grows freely.
    free = BalanceController(BalanceLaw(kf=1.0), P)
    for _ in range(100):
        free.update(0.01, 0.0, 0.0, heel_n=30.0, toe_n=10.0)
    assert free.integral == pytest.approx(20.0)


def test_bumpless_theta_d():
    c = BalanceController(BalanceLaw(), P)
    theta_d = c.theta_d_for_torque(0.05, 0.0, 0.3)
    c.reset(theta_d_rad=theta_d)
    assert c.torque_nm(0.05, 0.0) == pytest.approx(0.3, abs=1e-12)
    with pytest.raises(ValueError, match='kp == 0'):
        BalanceController(BalanceLaw(kp=0.0), P).theta_d_for_torque(0.0, 0.0, 0.1)


def test_closed_loop_with_the_plant_settles_at_the_stationary_angle():
    plant = PlanePlant(P)
    c = BalanceController(BalanceLaw(), P)
    f = plant.forces(0.0, ground_tilt_rad=0.1)
    for _ in range(12000):
        s = plant.state
        tau = c.update(0.001, s.theta_rad, s.dtheta_radps, heel_n=f.heel_n, toe_n=f.toe_n)
        f = plant.step(tau, 0.001, ground_tilt_rad=0.1)
    assert plant.contact is Contact.FLAT
    assert plant.state.theta_rad == pytest.approx(stationary_angle_rad(P, 0.1), abs=1e-4)
    assert f.heel_n == pytest.approx(f.toe_n, abs=0.05)


@pytest.mark.parametrize(
    ('args', 'kwargs', 'words'),
    [
        ((0.001, math.nan, 0.0), {'heel_n': 1.0, 'toe_n': 1.0}, 'non-finite measurement theta'),
        ((0.001, 0.0, math.inf), {'heel_n': 1.0, 'toe_n': 1.0}, 'non-finite measurement dth'),
        ((0.001, 0.0, 0.0), {}, 'force-form laws .* need heel_n and toe_n'),
        ((0.001, 0.0, 0.0), {'heel_n': 1.0}, 'heel_n and toe_n must both be given'),
        ((0.001, 0.0, 0.0), {'heel_n': math.inf, 'toe_n': 1.0}, 'non-finite measurement heel'),
        ((0.001, 0.0, 0.0), {'heel_n': 'x', 'toe_n': 1.0}, 'heel_n is not a number'),
        # an int too large for a float: math.isfinite raises OverflowError, not TypeError
        ((0.001, 10**400, 0.0), {'heel_n': 1.0, 'toe_n': 1.0}, 'theta_rad is an int too large'),
        pytest.param((0.001, 0.0, 0.0), {'heel_n': 1.0, 'toe_n': 10**5000},
                     'toe_n is an int too large', id='int_beyond_the_digit_limit'),
    ],
)
def test_bad_measurements_give_zero_torque_and_a_fault_never_raise(args, kwargs, words):
    ctrl = BalanceController(BalanceLaw(), P)
    ctrl.update(0.001, 0.1, 0.0, heel_n=30.0, toe_n=10.0)
    held = ctrl.integral
    assert ctrl.update(*args, **kwargs) == 0.0
    assert re.search(words, ctrl.fault)
    assert ctrl.integral == held and ctrl.last_torque_nm == 0.0 and ctrl.fault_count == 1
    # The next good measurement clears the fault.
    assert ctrl.update(0.001, 0.1, 0.0, heel_n=30.0, toe_n=10.0) != 0.0
    assert ctrl.fault is None and ctrl.integral == pytest.approx(held + 0.02)


@pytest.mark.parametrize('dt_s', [0.0, -0.001, 0.5, math.nan, math.inf, 10**400,
                                  pytest.param(10**5000, id='int_beyond_the_digit_limit')])
def test_dt_out_of_range_holds_the_integral_and_is_flagged(dt_s):
    ctrl = BalanceController(BalanceLaw(), P)
    ctrl.update(0.001, 0.1, 0.0, heel_n=30.0, toe_n=10.0)
    held = ctrl.integral
    tau = ctrl.update(dt_s, 0.1, 0.0, heel_n=30.0, toe_n=10.0)
    assert ctrl.integral == held
    assert ctrl.dt_fault is not None and 'dt_s must be in (0, 0.1] s' in ctrl.dt_fault
    assert ctrl.fault is None
    assert tau == pytest.approx(ctrl.torque_nm(0.1, 0.0))
    ctrl.update(0.001, 0.1, 0.0, heel_n=30.0, toe_n=10.0)
    assert ctrl.dt_fault is None and ctrl.integral == pytest.approx(held + 0.02)


def test_cop_law_given_an_int_too_large_for_a_float_faults_never_raises():
    # the CoP law's one-test fast path catches OverflowError as well as TypeError
    ctrl = BalanceController(BalanceLaw(kind=LawKind.GC_COP), P)
    for args in ((0.001, 10**400, 0.0), (0.001, 0.0, -(10**400))):
        assert ctrl.update(*args, cop_m=0.0) == 0.0
        assert 'is an int too large for a float' in ctrl.fault
    assert ctrl.update(0.001, 0.0, 0.0, cop_m=10**400) == 0.0
    assert ctrl.fault == 'measurement cop_m is an int too large for a float'


def test_dt_out_of_range_does_not_move_a_saturated_integral():
    ctrl = BalanceController(BalanceLaw(kf=1.0, torque_limit_nm=0.5), P)
    ctrl.update(0.001, 0.3, 0.0, heel_n=10.0, toe_n=30.0)
    held = ctrl.integral
    ctrl.update(0.5, 0.3, 0.0, heel_n=10.0, toe_n=30.0)
    assert ctrl.integral == held and ctrl.dt_fault is not None


def test_cop_is_clipped_to_the_support_polygon_and_flagged():
    law = BalanceLaw(kind='gc-cop', kf=90.0)
    ctrl = BalanceController(law, P)
    ctrl.update(0.001, 0.0, 0.0, cop_m=0.5)
    assert ctrl.cop_clipped
    assert ctrl.last_error == pytest.approx(-P.foot_half_length_m)
    assert ctrl.integral == pytest.approx(-P.foot_half_length_m * 0.001)
    ctrl.update(0.001, 0.0, 0.0, cop_m=0.01)
    assert not ctrl.cop_clipped and ctrl.last_error == pytest.approx(-0.01)
    # Computed from heel/toe readings with a negative (offset) heel: |CoP| > l, clipped.
    ctrl.update(0.001, 0.0, 0.0, heel_n=-5.0, toe_n=30.0)
    assert ctrl.cop_clipped and ctrl.last_error == pytest.approx(-P.foot_half_length_m)
    narrow = BalanceController(law, P, cop_limits_m=(-0.02, 0.03))
    narrow.update(0.001, 0.0, 0.0, cop_m=-0.05)
    assert narrow.cop_clipped and narrow.last_error == pytest.approx(0.02)
    for bad in ((0.03, -0.02), (math.nan, 0.01), 'ab', (1.0,)):
        with pytest.raises(ValueError, match='cop_limits_m'):
            BalanceController(law, P, cop_limits_m=bad)


def test_bad_cop_update_and_construction():
    cop = BalanceController(BalanceLaw(kind='gc-cop', kf=10.0), P)
    assert cop.update(0.001, 0.0, 0.0) == 0.0
    assert 'needs cop_m or heel_n and toe_n' in cop.fault
    assert cop.update(0.001, 0.0, 0.0, cop_m=math.nan) == 0.0
    assert 'non-finite measurement cop_m' in cop.fault
    with pytest.raises(ValueError, match='law must be a BalanceLaw'):
        BalanceController('gc')
    with pytest.raises(ValueError, match='min_total_force_n'):
        BalanceController(BalanceLaw(), P, min_total_force_n=-1.0)
    with pytest.raises(ValueError, match='integral must be finite'):
        BalanceController(BalanceLaw(), P).reset(integral=math.nan)


@pytest.mark.parametrize(('args', 'kwargs', 'words'), [
    ((0.001, 'x', 0.0), {'cop_m': 0.01}, 'measurement theta_rad is not a number'),
    ((0.001, 0.0, None), {'cop_m': 0.01}, None),          # None is skipped, as before
    ((0.001, 0.0, math.nan), {'cop_m': 'x'}, 'non-finite measurement dtheta_radps'),
    ((0.001, 0.0, 0.0), {'cop_m': 'x'}, 'measurement cop_m is not a number'),
    ((0.001, 0.0, 0.0), {'cop_m': math.inf}, 'non-finite measurement cop_m'),
    ((0.001, 0.0, 0.0), {'cop_m': 0.01, 'heel_n': 1.0}, 'heel_n and toe_n must both be'),
])
def test_the_cop_laws_one_test_path_reports_as_the_checks(args, kwargs, words):
    # The CoP law's common case skips the per-value checks; any doubt goes through them.
    ctrl = BalanceController(BalanceLaw(kind='gc-cop', kf=10.0), P)
    try:
        ctrl.update(*args, **kwargs)
    except TypeError:  # None for dtheta reaches the arithmetic, as it always did
        assert words is None
        return
    assert words is not None and words in ctrl.fault


def test_the_cop_laws_one_test_path_gives_the_same_torque_for_any_real_type():
    law = BalanceLaw(kind='gc-cop', kd=0.5, kp=20.0, kf=90.0)
    ref = BalanceController(law, P)
    for value in (0.01, 1, True, np.float64(0.01), np.float32(0.01)):
        ctrl = BalanceController(law, P)
        assert ctrl.update(0.001, value, value, cop_m=value) == pytest.approx(
            ref.update(0.001, float(value), float(value), cop_m=float(value)), rel=1e-6)
        ref.reset()
        assert ctrl.fault is None
