"""The balance laws (1), (2), (19), (20), (22): torque formula, kinds, validation."""

from __future__ import annotations

import math

import pytest

from balance_controller.control_law import (
    EQUATION_KINDS,
    BalanceLaw,
    LawKind,
    cop_gain_from_force_gain,
    law_coefficients,
)
from biped_common.law_kernels import cop_error, force_error, law_torque
from biped_common.model import PlaneParams

P = PlaneParams()


def _tau(law, theta, omega, z):
    return law_torque(math.sin(theta), math.cos(theta), theta, omega, z,
                      law_coefficients(law, P))


@pytest.mark.parametrize(('theta', 'omega', 'z'), [(0.1, -0.2, 3.0), (-0.3, 1.0, -7.0)])
def test_law_torques_are_the_papers(theta, omega, z):
    kd, kp, kf, thd = 1.25, 6.0, 0.075, 0.02
    mgl = 4.0 * 9.81 * 0.15
    pd_term = -kd * omega + kp * (thd - theta) + kf * z
    assert _tau(BalanceLaw(kind='no-gc', theta_d_rad=thd), theta, omega, z) == pytest.approx(
        pd_term, abs=1e-12)                                                   # (1)
    assert _tau(BalanceLaw(theta_d_rad=thd), theta, omega, z) == pytest.approx(
        pd_term - mgl * math.sin(theta), abs=1e-12)                           # (2)
    assert _tau(BalanceLaw(theta_d_rad=thd, dalpha_rad=-0.1), theta, omega, z) == pytest.approx(
        pd_term - mgl * math.sin(theta + 0.1), abs=1e-12)                     # (22)
    assert _tau(BalanceLaw(theta_d_rad=thd, gravity_moment_nm=5.0), theta, omega, z) == \
        pytest.approx(pd_term - 5.0 * math.sin(theta), abs=1e-12)


def test_integrands():
    assert force_error(3.0, 1.0) == 2.0                         # (19): F_H - F_T - F_d
    # (20): P_d - P_CoP with P_CoP = l (F_T - F_H) / (F_T + F_H); here F_H=10, F_T=30.
    assert cop_error(-20.0, 40.0, 0.06, 0.01) == pytest.approx(0.01 - 0.06 * 20.0 / 40.0)


def test_cop_gain_conversion_reproduces_sec_4_2_and_4_3():
    # The paper's gain conversion: K_f(CoP) = K_f(force) / K_w, K_w = l / (F_T + F_H):
    # 0.18 -> 90 for a 40 N robot with l = 0.08 m.
    robot = PlaneParams(body_mass_kg=40.0 / 9.81, foot_mass_kg=0.0, foot_half_length_m=0.08,
                        body_inertia_kgm2=0.2)
    assert cop_gain_from_force_gain(0.18, robot) == pytest.approx(90.0)
    assert robot.kw_m_per_n == pytest.approx(0.002)


def test_equation_numbers_map_to_kinds():
    assert EQUATION_KINDS == {1: LawKind.NO_GC, 2: LawKind.GC, 19: LawKind.GC,
                              20: LawKind.GC_COP, 22: LawKind.GC}
    law = BalanceLaw.for_equation(22, dalpha_rad=-0.1)
    assert law.kind is LawKind.GC and law.dalpha_rad == -0.1
    assert BalanceLaw(kind='gc-cop').kind is LawKind.GC_COP
    assert LawKind.NO_GC.gravity_compensated is False
    assert LawKind.GC_COP.cop_form is True
    with pytest.raises(ValueError, match='no balance law with equation number 3'):
        BalanceLaw.for_equation(3)


def test_defaults_are_table_1_and_options_off():
    law = BalanceLaw()
    assert (law.kind, law.kd, law.kp, law.kf) == (LawKind.GC, 1.25, 6.0, 0.075)
    assert law.torque_limit_nm is None and law.integral_limit is None
    assert law.compensation_moment_nm(P) == pytest.approx(P.gravity_moment_nm)
    assert BalanceLaw(kind='no-gc').compensation_moment_nm(P) == 0.0


@pytest.mark.parametrize(
    ('kwargs', 'words'),
    [
        ({'kind': 'pid'}, "unknown law kind 'pid'"),
        ({'kd': math.nan}, 'kd must be finite'),
        ({'kf': '0.1'}, 'kf must be a real number'),
        ({'kind': 'gc-cop', 'fd_n': 1.0}, 'fd_n \\(law 19\\) needs a force-form law'),
        ({'pd_m': 0.01}, 'pd_m \\(law 20\\) needs the gc-cop law'),
        ({'kind': 'no-gc', 'dalpha_rad': 0.1}, 'dalpha_rad \\(law 22\\) needs a gravity'),
        ({'torque_limit_nm': 0.0}, 'torque_limit_nm must be > 0'),
        ({'integral_limit': -1.0}, 'integral_limit must be > 0'),
        ({'gravity_moment_nm': -1.0}, 'gravity_moment_nm must be >= 0'),
        ({'torque_limit_nm': math.inf}, 'torque_limit_nm must be finite'),
    ],
)
def test_bad_laws_raise_with_reason(kwargs, words):
    with pytest.raises(ValueError, match=words):
        BalanceLaw(**kwargs)
