"""The claims of the paper's Sec. 3 (Figs. 4-8) on the model, Table 1, alpha = 0.1.

Defaults: I = 0.15 kg m^2, m = 0.12 kg, h = 0, unilateral contacts (the foot lifts);
``BILATERAL`` is the paper's apparent simulator (reactions may go negative).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from balance_controller.analysis import Load
from balance_controller.analysis.stability import equilibrium, linearized_matrix, loop_from_law
from balance_controller.control_law import BalanceLaw
from balance_controller.simulation import settling_time, simulate, simulate_batch
from biped_common.model import Contact, PlaneParams
from biped_common.model.loads import ramp_profile, step_profile

UNILATERAL = PlaneParams()
BILATERAL = PlaneParams(bilateral_contact=True)
ALPHA = 0.1


def _converged(summary, target=-ALPHA, tol=1e-3):
    return abs(summary['final_theta'] - target) < tol


def linear_theta(params, law, alpha, time_s):
    """theta(t) of the linearised loop (24) from theta = 0 at rest, integral 0.

    A closed form (the matrix exponential about the equilibrium (12)), independent of the
    simulator.
    """
    load = Load(ground_tilt_rad=alpha)
    loop = loop_from_law(law, params, load)
    a = linearized_matrix(params, loop.gains, load, loop.rho)
    eq = equilibrium(params, loop.gains, load, loop.rho)
    x0 = np.array([-eq.theta_rad, 0.0, -eq.tau_f_ns])
    return np.array([eq.theta_rad + (expm(a * t) @ x0)[0] for t in time_s])


def linear_heel_force(params, law, alpha, time_s):
    """F_H(t) on the linearised loop (24) after a step of the slope to alpha at t = 0.

    theta, its rate and acceleration and the integral from the matrix exponential (as
    `linear_theta`), the torque from the law, F_H from the reactions (4)-(5) evaluated on
    them: a closed form, independent of the simulator (the reactions' algebra is the
    model's).
    """
    load = Load(ground_tilt_rad=alpha)
    loop = loop_from_law(law, params, load)
    g = loop.gains
    a = linearized_matrix(params, g, load, loop.rho)
    eq = equilibrium(params, g, load, loop.rho)
    x0 = np.array([-eq.theta_rad, 0.0, -eq.tau_f_ns])
    big_m, m, length = params.body_mass_kg, params.foot_mass_kg, params.com_distance_m
    grav, half = params.gravity_mps2, params.foot_half_length_m
    out = []
    for t in time_s:
        x = expm(a * t) @ x0
        accel = (a @ x)[1]
        theta, omega, tau_f = eq.theta_rad + x[0], x[1], eq.tau_f_ns + x[2]
        tau = (-g.kd * omega + g.kp * (g.theta_d_rad - theta) + g.kf * tau_f
               - big_m * grav * length * np.sin(theta))
        f_y = (big_m * grav * np.cos(alpha)
               - big_m * length * (accel * np.sin(theta) + omega ** 2 * np.cos(theta)))
        out.append(0.5 * (m * grav + f_y + tau / half))
    return np.array(out)


# Fig. 4 ---------------------------------------------------------------------------------

def test_fig4_integral_feedback_brings_theta_to_minus_alpha_with_zero_torque_and_fh_eq_ft():
    r = simulate(UNILATERAL, BalanceLaw(kf=0.075), slope=ALPHA)
    s = r.summary
    assert s['final_theta'] == pytest.approx(-ALPHA, abs=1e-6)
    assert s['final_tau'] == pytest.approx(0.0, abs=1e-5)
    assert s['final_fh_minus_ft'] == pytest.approx(0.0, abs=1e-4)
    assert not s['contact_lost']
    assert s['settling_time'] is not None and s['settling_time'] < 4.0


def test_fig4_without_force_feedback_the_body_stays_displaced_with_torque():
    s = simulate(UNILATERAL, BalanceLaw(kf=0.0), slope=ALPHA).summary
    assert abs(s['final_theta'] + ALPHA) > 0.1          # far from the vertical -alpha
    assert abs(s['final_tau']) > 0.5                    # holding the external moment
    assert abs(s['final_fh_minus_ft']) > 5.0            # CoP off the foot centre
    assert s['settling_time'] is None


def test_fig4_convergence_speeds_up_with_kf_then_turns_oscillatory():
    kfs = [0.025, 0.05, 0.075, 0.1, 0.15, 0.2, 0.25]
    batch = simulate_batch(UNILATERAL, BalanceLaw(), {'kf': kfs}, slope=ALPHA, record_every=10)
    settle = [s['settling_time'] for s in batch.summaries]
    assert all(_converged(s) for s in batch.summaries[:6])
    # Kf = 0.25 still swings after 15 s (bounded, no contact lost): lightly damped.
    assert settle[6] is None and not batch.summaries[6]['contact_lost']
    assert _converged(batch.summaries[6], tol=0.05)
    # Faster up to Kf = 0.1 ...
    assert settle[0] > settle[1] > settle[2] > settle[3]
    # ... and overshooting the final angle more and more beyond it (oscillatory).
    theta = batch.series['theta_rad']
    overshoot = -(theta.min(axis=0) + ALPHA)
    assert np.all(overshoot[:4] < 1e-4)
    assert 0.01 < overshoot[4] < overshoot[5] < overshoot[6]
    assert settle[5] > settle[3]


def test_fig4_kf_0_3_is_unstable_and_the_foot_rotates():
    r = simulate(UNILATERAL, BalanceLaw(kf=0.3), slope=ALPHA)
    assert r.summary['contact_lost']
    assert np.any(r.contact == Contact.ON_TOE) or np.any(r.contact == Contact.ON_HEEL)
    assert r.fell
    # The paper's bilateral simulator diverges as well (no foot lift needed).
    rb = simulate(BILATERAL, BalanceLaw(kf=0.3), slope=ALPHA)
    assert not _converged(rb.summary, tol=0.05)


# Fig. 5 ---------------------------------------------------------------------------------

@pytest.mark.parametrize('params', [UNILATERAL, BILATERAL], ids=['unilateral', 'bilateral'])
def test_fig5_law_1_is_unstable_at_kf_0_05_where_law_2_is_stable(params):
    with_gc = simulate(params, BalanceLaw(kind='gc', kf=0.05), slope=ALPHA)
    without = simulate(params, BalanceLaw(kind='no-gc', kf=0.05), slope=ALPHA)
    assert _converged(with_gc.summary) and not with_gc.summary['contact_lost']
    assert without.fell or not _converged(without.summary, tol=0.05)
    # Growing oscillation: the last 5 s swing more than the 5 s before them.
    th = without.theta_rad
    if not without.fell:
        assert np.ptp(th[-5000:]) > np.ptp(th[-10000:-5000])


# Fig. 6 ---------------------------------------------------------------------------------

def test_fig6_compensation_error_still_converges_to_minus_alpha():
    dalphas = [-0.15, -0.1, -0.05, 0.0, 0.05, 0.1]
    batch = simulate_batch(UNILATERAL, BalanceLaw(), {'dalpha_rad': dalphas}, slope=ALPHA,
                           duration_s=15.0, record_every=1)
    for s in batch.summaries:
        assert s['final_theta'] == pytest.approx(-ALPHA, abs=1e-5)
        assert not s['contact_lost']
        assert s['settling_time'] is not None                              # 2 % band
    t = batch.time_s
    theta = batch.series['theta_rad']
    # Independent of the simulator: each run follows the linearised loop (24) (matrix
    # exponential about the equilibrium (12)) and settles when it does (2 % band).
    every = slice(None, None, 10)
    t_lin = []
    for i, da in enumerate(dalphas):
        lin = linear_theta(UNILATERAL, BalanceLaw(dalpha_rad=da), ALPHA, t[every])
        assert np.max(np.abs(theta[every, i] - lin)) < 0.1 * ALPHA, da
        t_lin.append(settling_time(t[every], lin, -ALPHA))
        assert batch.summaries[i]['settling_time'] == pytest.approx(t_lin[-1], abs=0.05), da
    # The paper: all settle "less than 3.0 s", dalpha = -0.1 "within 2.0 s". Both are
    # missed, by what the closed form predicts: its worst 3.41 s (dalpha = 0.1) and 2.64 s
    # (dalpha = -0.1), the simulated runs within 0.05 s of it (above). With a 5 % band the
    # 3.0 s holds, the 2.0 s not (docs/paper-claims.md).
    assert max(t_lin) > 3.0 + 0.3
    assert t_lin[dalphas.index(-0.1)] > 2.0 + 0.5
    # Over-compensation (dalpha = -0.15): the fastest approach, then a reversal (theta
    # backs off before creeping to -alpha); dalpha > -0.1: an inverse response (theta
    # first goes positive, with the push), larger for larger dalpha.
    t90 = [t[np.argmax(theta[:, i] <= -0.09)] for i in range(len(dalphas))]
    assert t90[0] == min(t90)
    early, later = theta[(t >= 0.5) & (t <= 1.0), 0], theta[(t >= 0.75) & (t <= 1.5), 0]
    assert later.max() - early.min() > 1e-3
    peaks = theta.max(axis=0)
    assert peaks[0] == 0.0 and peaks[1] == 0.0
    assert 0.0 < peaks[2] < peaks[3] < peaks[4] < peaks[5]


# Fig. 7 ---------------------------------------------------------------------------------

def test_fig7_larger_steps_converge_but_lose_the_heel_at_0_25():
    alphas = [0.1, 0.15, 0.2, 0.25]
    slopes = [step_profile(a, start_s=1.0) for a in alphas]
    bil = simulate_batch(BILATERAL, BalanceLaw(), slope=slopes)
    for a, s in zip(alphas, bil.summaries, strict=True):
        assert s['final_theta'] == pytest.approx(-a, abs=1e-4)
    assert [s['contact_lost'] for s in bil.summaries] == [False, False, False, True]
    lost = bil.summaries[3]['contact_lost_time']
    assert bil.summaries[3]['min_fh'] < 0.0
    assert 1.0 < lost < 1.0 + bil.summaries[3]['settling_time']
    # The paper: F_H < 0 "around 1.1 s" for 0.25, and not for 0.2. The closed form (the
    # linearised loop's F_H) crosses 0 at 1.196 s: the paper's 1.1 s is missed by what it
    # predicts, the simulated 1.208 s within 0.03 s of it.
    tau = np.arange(0.0, 3.0, 0.001)
    fh_025 = linear_heel_force(BILATERAL, BalanceLaw(), 0.25, tau)
    t_cross = 1.0 + tau[np.argmax(fh_025 < 0.0)]
    assert lost == pytest.approx(t_cross, abs=0.03)
    assert t_cross > 1.1 + 0.05
    # 0.2 keeps the heel by 0.117 N only: the boundary between 0.2 and 0.25 is inside the
    # linearisation's own error (its closed form even takes 0.2 to -0.78 N), so the claim
    # holds on this model with I = 0.15, m = 0.12 and not on every I, m (docs).
    assert 0.0 < bil.summaries[2]['min_fh'] < 0.5
    assert linear_heel_force(BILATERAL, BalanceLaw(), 0.2, tau).min() < 0.5
    # With unilateral contacts the heel lifts at the same instant and the robot tips
    # over its toe: the "balance was lost" the paper infers from F_H < 0.
    uni = simulate(UNILATERAL, BalanceLaw(), slope=slopes[3])
    assert uni.summary['contact_lost_time'] == pytest.approx(lost)
    assert np.any(uni.contact == Contact.ON_TOE)
    assert uni.fell


# Fig. 8 ---------------------------------------------------------------------------------

def test_fig8_slower_ramps_keep_the_heel_down_at_alpha_0_3():
    ramps = [0.0, 0.5, 1.0, 1.5, 2.0, 3.0]
    slopes = [ramp_profile(0.3, start_s=1.0, ramp_s=d) for d in ramps]
    batch = simulate_batch(UNILATERAL, BalanceLaw(), slope=slopes)
    lost = [s['contact_lost'] for s in batch.summaries]
    assert lost == [True, True, False, False, False, False]
    min_fh = [s['min_fh'] for s in batch.summaries]
    assert all(f > 0.0 for f in min_fh[2:])
    assert min_fh[2] < min_fh[3] < min_fh[4] < min_fh[5]     # slower = more margin
    # The paper: "if dT is set larger than 1 s" F_H stays positive. dT = 1 s itself keeps
    # the heel by 0.80 N only (negative for I = 0.25 kg m^2: docs/paper-claims.md).
    assert 0.0 < min_fh[2] < 1.0
    for s in batch.summaries[2:]:
        assert s['final_theta'] == pytest.approx(-0.3, abs=1e-4)
