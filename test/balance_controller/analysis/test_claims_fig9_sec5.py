"""The paper's Fig. 9 (fast response) and Sec. 5 (gain margin) claims, checked on the model."""

import itertools

import numpy as np
import pytest
from scipy.linalg import expm

from balance_controller.analysis import Load, analyze_law
from balance_controller.analysis.stability import equilibrium, linearized_matrix, loop_from_law
from balance_controller.control_law.laws import BalanceLaw
from balance_controller.simulation import settling_time, simulate, simulate_batch
from biped_balance.figures import FIG9_POLE_RADPS, fig9_law, inverse_response_rad
from biped_common.model.params import PlaneParams

ALPHA = 0.1


def test_fig9_gains_settle_in_about_0_6_s_without_inverse_response():
    params = PlaneParams()
    law = fig9_law(params, ALPHA)
    result = simulate(params, law, slope=ALPHA, duration_s=5.0)
    summary = result.summary
    assert summary['final_theta'] == pytest.approx(-ALPHA, abs=1e-6)
    # "about 0.6 s settling time": the pole (-13 rad/s) was chosen for it, so a band
    # around 0.6 s would only restate that choice (paper, measured and the pole side by
    # side in docs/paper-claims.md). Independent: the simulated run settles when the
    # linearised loop (24) with these roots does (matrix exponential, 2 % band).
    load = Load(ground_tilt_rad=ALPHA)
    loop = loop_from_law(law, params, load)
    a = linearized_matrix(params, loop.gains, load, loop.rho)
    eq = equilibrium(params, loop.gains, load, loop.rho)
    t = result.time_s[::5]
    x0 = np.array([-eq.theta_rad, 0.0, -eq.tau_f_ns])
    lin = np.array([eq.theta_rad + (expm(a * ti) @ x0)[0] for ti in t])
    assert np.max(np.abs(result.theta_rad[::5] - lin)) < 1e-3
    assert summary['settling_time'] == pytest.approx(settling_time(t, lin, -ALPHA), abs=0.01)
    # "without inverse response": theta never moves toward +theta by more than 1 % of
    # the 0.1 rad step (it cannot be exactly 0: the slope accelerates theta positively
    # at t = 0, and theta/load = (l s - K_f)/(25) has its zero at K_f/l > 0).
    inverse = inverse_response_rad(result.time_s, result.theta_rad)
    assert inverse <= 0.01 * ALPHA
    # No overshoot either: theta stays above -alpha minus the settling band.
    assert np.min(result.theta_rad) >= -ALPHA * 1.02
    # The foot stays flat, the loop keeps a positive gain margin.
    assert not summary['contact_lost']
    assert summary['min_fh'] > 5.0
    report = analyze_law(params, law, Load(ground_tilt_rad=ALPHA))
    assert report.routh_stable
    assert report.gain_margin > 0.1
    roots = np.array([complex(*r) for r in report.eigenvalues])
    np.testing.assert_allclose(roots.real, -FIG9_POLE_RADPS, rtol=1e-3)


def test_table1_gains_are_slower_and_show_inverse_response():
    # The contrast that makes Fig. 9 a claim: the Table 1 gains settle in ~3 s and first
    # swing theta the wrong way by more than half the final displacement.
    params = PlaneParams()
    result = simulate(params, BalanceLaw(), slope=ALPHA, duration_s=8.0)
    assert result.summary['settling_time'] > 2.0
    assert inverse_response_rad(result.time_s, result.theta_rad) > 0.5 * ALPHA


def _simulated_stable(theta_rad, fell, target_rad):
    """Stable if the run did not fall and its error still shrinks at the end of the run."""
    if fell:
        return False
    err = np.abs(theta_rad - target_rad)
    third = err.size // 3
    late = float(np.max(err[-third:]))  # last 5 s of 15 (longer than the slowest swing)
    before = float(np.max(err[-2 * third:-third]))
    return late < 1e-9 or late < before


def test_sec5_gain_margin_larger_with_compensation_and_its_sign_predicts_simulation():
    # Bilateral contact so the nonlinear run obeys the same equations as the linear
    # analysis (no foot rotation); a small slope keeps the motion near the equilibrium.
    params = PlaneParams(bilateral_contact=True)
    slope = 0.02
    load = Load(ground_tilt_rad=slope)
    grid = np.array(list(itertools.product((0.6, 1.25, 3.0), (7.0, 12.0, 28.2),
                                           (0.02, 0.075, 0.3, 1.0))))
    lanes = {'kd': grid[:, 0], 'kp': grid[:, 1], 'kf': grid[:, 2]}
    margins = {}
    agree, judged, skipped, unstable = 0, 0, 0, 0
    for kind in ('gc', 'no-gc'):
        batch = simulate_batch(params, BalanceLaw(kind=kind), lanes, slope=slope,
                               duration_s=15.0, record_every=10)
        margins[kind] = []
        for i, (kd, kp, kf) in enumerate(grid):
            report = analyze_law(params, BalanceLaw(kind=kind, kd=kd, kp=kp, kf=kf), load)
            margins[kind].append(report.gain_margin)
            slowest = max(re for re, _ in report.eigenvalues)
            if abs(report.gain_margin) < 0.05 or -0.1 < slowest < 0.0:
                skipped += 1  # too near the boundary / too slow to judge in 15 s
                continue
            judged += 1
            unstable += report.gain_margin < 0
            stable = _simulated_stable(batch.series['theta_rad'][:, i], batch.fell[i],
                                       report.theta_eq)
            agree += stable == (report.gain_margin > 0)
    assert np.all(np.array(margins['gc']) > np.array(margins['no-gc']))
    assert judged >= 60
    assert 15 <= unstable <= judged - 15  # both verdicts are exercised
    assert skipped <= 12
    assert agree == judged
