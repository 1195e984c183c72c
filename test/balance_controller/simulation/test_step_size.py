"""RK4 step-size check: a dt that makes RK4 amplify a damped mode of the loop is refused."""

from __future__ import annotations

import numpy as np
import pytest

from balance_controller.analysis import Load, analyze_law
from balance_controller.control_law import BalanceLaw
from balance_controller.control_law.laws import law_coefficients
from balance_controller.simulation import simulate, simulate_batch
from balance_controller.simulation.step_size import (
    RK4_REAL_AXIS_BOUND,
    flat_mode_eigenvalues,
    max_stable_dt_s,
    rk4_amplification,
)
from biped_balance.cli import main
from biped_common.model import PlaneParams
from biped_common.model.dynamics import model_constants, slope_load, stationary_angle_rad

P = PlaneParams()


def test_rk4_region_bounds():
    assert rk4_amplification(-RK4_REAL_AXIS_BOUND) == pytest.approx(1.0)
    assert max_stable_dt_s(np.array([-1.0 + 0j])) == pytest.approx(RK4_REAL_AXIS_BOUND)
    assert max_stable_dt_s(np.array([-1e-12 + 1j])) == pytest.approx(2.0 * np.sqrt(2.0))


@pytest.mark.parametrize(('kind', 'kf'), [('gc', 0.075), ('no-gc', 0.05), ('gc-cop', 90.0)])
def test_eigenvalues_are_those_of_the_linear_analysis(kind, kf):
    law = BalanceLaw(kind=kind, kf=kf)
    theta = stationary_angle_rad(P, 0.1)
    fx, fy = slope_load(np.sin, np.cos, P.body_mass_kg, P.gravity_mps2, 0.1)
    eig = flat_mode_eigenvalues(model_constants(P), law_coefficients(law, P), law.kind.cop_form,
                                law.fd_n, law.pd_m, theta, fx, fy)[0]
    ref = np.array([complex(a, b) for a, b in analyze_law(P, law, Load(0.1)).eigenvalues])
    assert np.allclose(np.sort_complex(eig), np.sort_complex(ref), atol=1e-5)


def test_simulate_refuses_a_step_too_large_for_the_damping_mode():
    # K_d = 1000 on I = 0.15: lambda ~ -6667 1/s, K_d dt / I = 6.7 > 2.785 at 1 ms; the
    # run used to end at theta = -3.2e7 rad without a word.
    with pytest.raises(ValueError, match=r'dt_s = 0.001 s is too large for RK4.*'
                       r'K_d dt / I = 6.67.*use dt_s <= 0.000418 s'):
        simulate(P, BalanceLaw(kd=1000.0), slope=0.1, duration_s=1.0)
    ok = simulate(P, BalanceLaw(kd=1000.0), slope=0.1, duration_s=1.0, dt_s=0.0004)
    assert not ok.fell and abs(ok.summary['final_theta']) < 0.2
    simulate(P, BalanceLaw(kd=400.0), slope=0.1, duration_s=0.1)   # 2.67 < 2.785: runs


def test_batch_refuses_naming_the_lane():
    with pytest.raises(ValueError, match=r'lane 1 \(and 1 more\): dt_s = 0.001 s is too large'):
        simulate_batch(P, BalanceLaw(), {'kd': [1.25, 1000.0, 2000.0]}, duration_s=0.1)
    with pytest.raises(ValueError, match=r'lane 0: dt_s = 0\.01 s is too large'):
        simulate_batch(P, BalanceLaw(), {'kd': [300.0, 1.25]}, duration_s=0.1, dt_s=0.01)


def test_cli_exits_2_with_one_line_naming_the_flag(capsys):
    assert main(['simulate', '--Kd', '1000']) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1
    assert err[0].startswith('biped-balance: error: --dt: 0.001 s is too large for RK4')
    assert 'use --dt <= 0.000418 s' in err[0]
