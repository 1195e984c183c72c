"""Tests of the LQR gain design of Sec. 4.3."""

import math

import numpy as np
import pytest
import scipy.linalg

from balance_controller.analysis import (
    PAPER_INPUT_WEIGHT,
    PAPER_STATE_WEIGHTS,
    Load,
    LoopGains,
    analyze,
    lqr_gains,
    open_loop_matrices,
)
from biped_common.model.params import PlaneParams


def _cost(params, load, rho, gains, weights, r):
    """LQR cost trace(X) summed over unit initial states, from the Lyapunov equation."""
    a, b = open_loop_matrices(params, load, rho)
    k = np.array([[gains.kp, gains.kd, -gains.kf]])
    closed = a - b @ k
    q = np.diag(weights) + r * k.T @ k
    x = scipy.linalg.solve_continuous_lyapunov(closed.T, -q)
    return float(np.trace(x))


@pytest.mark.parametrize('rho', [0.0, 1.0])
def test_lqr_gains_stabilise_and_are_optimal(rho):
    params = PlaneParams()
    load = Load(ground_tilt_rad=0.0)
    result = lqr_gains(params, load, rho, PAPER_STATE_WEIGHTS, PAPER_INPUT_WEIGHT)
    assert max(re for re, _ in result.closed_loop_eigenvalues) < 0.0
    gains = LoopGains(kd=result.kd, kp=result.kp, kf=result.kf)
    assert analyze(params, gains, load, rho).routh_stable
    best = _cost(params, load, rho, gains, PAPER_STATE_WEIGHTS, PAPER_INPUT_WEIGHT)
    for name in ('kd', 'kp', 'kf'):
        for factor in (0.9, 1.1):
            values = {'kd': result.kd, 'kp': result.kp, 'kf': result.kf}
            values[name] *= factor
            worse = _cost(params, load, rho, LoopGains(**values), PAPER_STATE_WEIGHTS, 30.0)
            assert worse > best


def test_lqr_kf_is_sqrt_of_weight_ratio_and_matches_the_paper():
    # K_f = sqrt(P_33 / Q) for this plant, whatever M, L, I, l: the paper's 0.18.
    for inertia in (0.09, 0.15, 0.4):
        params = PlaneParams(body_inertia_kgm2=inertia, foot_half_length_m=0.08)
        result = lqr_gains(params, Load(ground_tilt_rad=0.087), 1.0)
        assert result.kf == pytest.approx(math.sqrt(1.0 / 30.0), rel=1e-6)
        assert round(result.kf, 2) == 0.18
    other = lqr_gains(PlaneParams(), Load(), 1.0, (1000.0, 1.0, 4.0), 25.0)
    assert other.kf == pytest.approx(0.4, rel=1e-6)


def test_gravity_compensation_lowers_the_lqr_stiffness():
    with_gc = lqr_gains(PlaneParams(), Load(ground_tilt_rad=0.1), 1.0)
    without = lqr_gains(PlaneParams(), Load(ground_tilt_rad=0.1), 0.0)
    assert with_gc.kp < without.kp
    assert set(with_gc.to_dict()) == {'Kd', 'Kp', 'Kf', 'closed_loop_eigenvalues'}


@pytest.mark.parametrize(
    ('weights', 'r', 'match'),
    [
        ((1000.0, 1.0), 30.0, '3 values'),
        ((1000.0, -1.0, 1.0), 30.0, 'state weight 1'),
        ((1000.0, math.nan, 1.0), 30.0, 'state weight 1'),
        ((0.0, 1.0, 1.0), 30.0, 'theta weight'),
        ((1000.0, 1.0, 1.0), 0.0, 'input_weight'),
        ((1000.0, 1.0, 1.0), math.inf, 'input_weight'),
    ],
)
def test_bad_weights_raise(weights, r, match):
    with pytest.raises(ValueError, match=match):
        lqr_gains(PlaneParams(), Load(), 1.0, weights, r)
