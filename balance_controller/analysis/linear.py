"""The linearised loop (24): its matrix, the plant for LQR, (25), Routh-Hurwitz, pole placement.

The corrected (24) (row 3, column 1 is ``-(rho*C_g + K_p)/l``) and its characteristic
polynomial (25) with the corrected p1' (see balance_controller/analysis/stability.py's
docstring for the errata).
"""

from __future__ import annotations

import numpy as np

from balance_controller.analysis.operating_point import (
    Load,
    LoopGains,
    check_number,
    check_rho,
    loop_coefficients,
)
from biped_common.model.params import PlaneParams
from biped_common.validation import check_positive


def linearized_matrix(
    params: PlaneParams, gains: LoopGains, load: Load, rho: float
) -> np.ndarray:
    """Return the closed-loop matrix of (24) (corrected), state (xi_1, xi_2, xi_3).

    xi_1 = theta - theta_f, xi_2 = dtheta/dt, xi_3 = tau_f - tau_f_eq.

    Args:
        params: model parameters.
        gains: loop gains.
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.

    Returns:
        3x3 array.
    """
    rho = check_rho(rho)
    c_f, c_g, c_comp = loop_coefficients(params, gains, load)
    inertia, half = params.body_inertia_kgm2, params.foot_half_length_m
    dtau_dtheta = -gains.kp - rho * c_comp
    return np.array(
        [
            [0.0, 1.0, 0.0],
            [(c_g - c_f + dtau_dtheta) / inertia, -gains.kd / inertia, gains.kf / inertia],
            [dtau_dtheta / half, -gains.kd / half, gains.kf / half],
        ]
    )


def open_loop_matrices(
    params: PlaneParams, load: Load, rho: float, dalpha_rad: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Return (A, B) of the plant seen by the law's feedback part, for LQR design.

    The input is ``v = -K_d*xi_2 - K_p*xi_1 + K_f*xi_3``, the law without its gravity
    compensation (which stays a feedforward term, linearised into A when rho = 1):
    ``tau = v - rho*C_comp*xi_1``. So ``v = -K x`` with ``K = [K_p, K_d, -K_f]``.

    Args:
        params: model parameters.
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.
        dalpha_rad: compensation error of (22).

    Returns:
        (A 3x3, B 3x1).
    """
    zero = LoopGains(kd=0.0, kp=0.0, kf=0.0, dalpha_rad=dalpha_rad)
    a_matrix = linearized_matrix(params, zero, load, rho)
    b_matrix = np.array(
        [[0.0], [1.0 / params.body_inertia_kgm2], [1.0 / params.foot_half_length_m]]
    )
    return a_matrix, b_matrix


def characteristic_polynomial(
    params: PlaneParams, gains: LoopGains, load: Load, rho: float
) -> tuple[float, float, float, float]:
    """Return (p3, p2, p1, p0) of (25): ``I l s^3 + (K_d l - K_f I) s^2 + p1' s + K_f p0'``.

    Args:
        params: model parameters.
        gains: loop gains.
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.

    Returns:
        The coefficients, highest power first (p3 = I*l > 0).
    """
    rho = check_rho(rho)
    c_f, c_g, c_comp = loop_coefficients(params, gains, load)
    inertia, half = params.body_inertia_kgm2, params.foot_half_length_m
    p3 = inertia * half
    p2 = gains.kd * half - gains.kf * inertia
    p1 = (c_f + gains.kp + rho * c_comp - c_g) * half
    p0 = gains.kf * (c_g - c_f)
    return p3, p2, p1, p0


def routh_hurwitz_stable(coefficients: tuple[float, float, float, float]) -> bool:
    """Return True if the cubic p3 s^3 + p2 s^2 + p1 s + p0 has all roots in Re s < 0.

    Args:
        coefficients: (p3, p2, p1, p0) with p3 > 0.

    Returns:
        The Routh-Hurwitz verdict (strict: a root on the imaginary axis is not stable).
    """
    if len(coefficients) != 4:
        msg = f'expected 4 coefficients (p3, p2, p1, p0), got {len(coefficients)}'
        raise ValueError(msg)
    p3, p2, p1, p0 = (check_number(f'p{3 - i}', c) for i, c in enumerate(coefficients))
    check_positive('p3', p3)
    return p2 > 0.0 and p1 > 0.0 and p0 > 0.0 and p2 * p1 > p0 * p3


def pole_placement_gains(
    params: PlaneParams,
    load: Load,
    poles: tuple[complex, complex, complex],
    rho: float = 1.0,
    theta_d_rad: float = 0.0,
) -> LoopGains:
    """Return the (K_d, K_p, K_f) that give (25) the requested roots.

    (25) has exactly three free coefficients, so any stable set of roots can be placed:
    with ``(s - r1)(s - r2)(s - r3) = s^3 + c2 s^2 + c1 s + c0`` and ``p3 = I l``,
    ``K_f = c0 I l / (C_g - C_f)``, ``K_d = (c2 I l + K_f I) / l`` and
    ``K_p = c1 I - C_f - rho C_g + C_g``.

    Args:
        params: model parameters.
        load: the load of the linearisation point.
        poles: three roots, complex ones in conjugate pairs.
        rho: 1 with gravity compensation, 0 without.
        theta_d_rad: theta_d of the returned gains.

    Returns:
        The gains (force units, dalpha = 0).
    """
    rho = check_rho(rho)
    roots = np.asarray(poles, dtype=complex)
    if roots.shape != (3,) or not np.all(np.isfinite(roots)):
        msg = f'poles must be 3 finite numbers, got {poles!r}'
        raise ValueError(msg)
    coeffs = np.poly(roots)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * max(1.0, float(np.max(np.abs(coeffs.real)))):
        msg = f'complex poles must come in conjugate pairs, got {poles!r}'
        raise ValueError(msg)
    c2, c1, c0 = (float(c) for c in coeffs.real[1:])
    zero = LoopGains(kd=0.0, kp=0.0, kf=0.0)
    c_f, c_g, c_comp = loop_coefficients(params, zero, load)
    inertia, half = params.body_inertia_kgm2, params.foot_half_length_m
    kf = c0 * inertia * half / (c_g - c_f)
    kd = (c2 * inertia * half + kf * inertia) / half
    kp = c1 * inertia - c_f - rho * c_comp + c_g
    return LoopGains(kd=kd, kp=kp, kf=kf, theta_d_rad=theta_d_rad)
