"""RK4 step-size check: refuse a dt that makes RK4 amplify a mode the closed loop damps.

Classic RK4 applied to a linear mode ``x' = lambda x`` multiplies it by
``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`` per step, ``z = dt * lambda``; it is stable
where ``|R(z)| <= 1`` (on the real axis ``-2.785 <= z <= 0``, on the imaginary axis
``|z| <= 2.828``). The loop's modes are the eigenvalues of its flat-foot linearisation
(theta, dtheta, tau_f) at the stationary angle of the run's final load: a numerical
Jacobian of the same dynamics and law the simulator integrates (any ankle height, laws
(1), (2), (19), (20), (22); saturation and anti-windup left out, as in the linear region).
Every mode with Re(lambda) <= 0 must have ``|R(dt lambda)| <= 1``; for a stiff damping
mode that is ``dt <= 2.785 I / K_d`` (K_d = 1000 on I = 0.15 kg m^2 allows 0.42 ms, not
the default 1 ms). Modes the continuous loop itself amplifies (Re > 0) are physics, not
numerics, and are not refused. Pivoting-foot modes are not checked.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from biped_common.law_kernels import cop_error, force_error, law_torque
from biped_common.model.dynamics import flat_constants, flat_dynamics, model_constants
from biped_common.model.params import PlaneParams

#: Where RK4's stability region meets the negative real axis (|R(z)| = 1), dimensionless.
RK4_REAL_AXIS_BOUND = 2.785293563405282
#: Slack on |R| so that a mode on the boundary (e.g. the integrator at 0) passes.
_R_TOLERANCE = 1e-9
_EPS = 1e-6


def rk4_amplification(z: Any) -> Any:
    """|R(z)| of classic RK4 for complex z = dt * lambda (floats or arrays)."""
    return np.abs(1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0))))


def flat_mode_eigenvalues(k: tuple, coeffs: tuple, cop_form: bool, fd_n: Any, pd_m: Any,
                          theta_rad: Any, fx_n: Any, fy_n: Any) -> np.ndarray:
    """Eigenvalues of the flat-foot closed loop linearised at theta_rad (at rest), 1/s.

    Args:
        k: model constants (`model_constants`), floats or per-lane arrays.
        coeffs: law constants (`law_coefficients`), floats or per-lane arrays.
        cop_form: the law integrates the CoP error (law 20).
        fd_n: F_d of law (19), N.
        pd_m: P_d of law (20), m.
        theta_rad: linearisation angle per lane (the stationary angle), rad.
        fx_n: body load along +x, N.
        fy_n: body load along +z, N.

    Returns:
        Complex array (lanes, 3) (lanes = 1 for floats).
    """
    kflat = flat_constants(k)
    half = k[4]
    theta0 = np.atleast_1d(np.asarray(theta_rad, dtype=float))
    zero = np.zeros_like(theta0)

    def rhs(theta: np.ndarray, omega: np.ndarray, z: np.ndarray) -> tuple[Any, Any]:
        s = np.sin(theta)
        c = np.cos(theta)
        tau = law_torque(s, c, theta, omega, z, coeffs)
        dd, diff, total, _tan = flat_dynamics(s, c, omega, tau, fx_n, fy_n, kflat)
        e = cop_error(diff, total, half, pd_m) if cop_form else force_error(diff, fd_n)
        return dd, e

    # The integral at rest: where the integrand vanishes at theta_rad (affine in z for the
    # force forms, nearly so for the CoP form; z = 0 if K_f = 0).
    z0 = zero
    for _ in range(4):                      # Newton on e(z); exact in one for the force forms
        e0 = rhs(theta0, zero, z0)[1]
        slope = (rhs(theta0, zero, z0 + _EPS)[1] - e0) / _EPS
        with np.errstate(divide='ignore', invalid='ignore'):
            z0 = z0 + np.where(slope != 0.0, -e0 / np.where(slope != 0.0, slope, 1.0), 0.0)
        z0 = np.where(np.isfinite(z0), z0, 0.0)
    jac = np.zeros((theta0.size, 3, 3))
    jac[:, 0, 1] = 1.0
    for col in range(3):
        d = [zero, zero, zero]
        d[col] = zero + _EPS
        plus = rhs(theta0 + d[0], zero + d[1], z0 + d[2])
        minus = rhs(theta0 - d[0], zero - d[1], z0 - d[2])
        jac[:, 1, col] = (plus[0] - minus[0]) / (2.0 * _EPS)
        jac[:, 2, col] = (plus[1] - minus[1]) / (2.0 * _EPS)
    return np.linalg.eigvals(jac)


def max_stable_dt_s(eigenvalues: np.ndarray) -> float:
    """The largest dt for which RK4 keeps every damped mode damped (inf if none), s."""
    best = np.inf
    for lam in np.ravel(eigenvalues):
        if not (lam.real <= 0.0 and abs(lam) > 0.0):
            continue
        lo, hi = 0.0, 2.0 * RK4_REAL_AXIS_BOUND / abs(lam)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if rk4_amplification(mid * lam) <= 1.0 + _R_TOLERANCE:
                lo = mid
            else:
                hi = mid
        best = min(best, lo)
    return float(best)


def unstable_lanes(eigenvalues: np.ndarray, dt_s: float) -> np.ndarray:
    """Per lane: some mode with Re(lambda) <= 0 has |R(dt lambda)| > 1 (bool array)."""
    damped = eigenvalues.real <= 0.0
    grows = rk4_amplification(dt_s * eigenvalues) > 1.0 + _R_TOLERANCE
    return np.any(damped & grows, axis=-1)


def step_size_message(eigenvalues: np.ndarray, dt_s: float, inertia_kgm2: float,
                      kd: float) -> str:
    """The refusal message for one lane's eigenvalues (3,) at dt_s."""
    damped = eigenvalues[eigenvalues.real <= 0.0]
    amp = rk4_amplification(dt_s * damped)
    lam = damped[int(np.argmax(amp))]
    lam_text = f'{lam.real:.4g}{lam.imag:+.4g}j' if lam.imag else f'{lam.real:.4g}'
    return (f'dt_s = {dt_s:g} s is too large for RK4: the closed loop\'s mode lambda = '
            f'{lam_text} 1/s gives |dt lambda| = {abs(dt_s * lam):.3g}, outside RK4\'s '
            f'stability region (|dt lambda| <= {RK4_REAL_AXIS_BOUND:.3g} on the real axis; '
            f'K_d dt / I = {kd * dt_s / inertia_kgm2:.3g}); use dt_s <= '
            f'{max_stable_dt_s(eigenvalues):.3g} s or smaller gains')


def check_step_size(params: PlaneParams, law: BalanceLaw, dt_s: float, theta_rad: float,
                    fx_n: float, fy_n: float) -> None:
    """Refuse a dt at which RK4 would amplify a mode the closed loop damps.

    Args:
        params: model parameters.
        law: the law.
        dt_s: the RK4 step, s.
        theta_rad: linearisation angle (the run's stationary angle), rad.
        fx_n: body load along +x at the end of the run, N.
        fy_n: body load along +z, N.

    Raises:
        ValueError: dt_s too large, naming the mode, |dt lambda|, K_d dt / I and the
            largest stable dt.
    """
    eig = flat_mode_eigenvalues(model_constants(params), law_coefficients(law, params),
                                law.kind.cop_form, law.fd_n, law.pd_m, theta_rad, fx_n, fy_n)
    if unstable_lanes(eig, dt_s)[0]:
        msg = step_size_message(eig[0], dt_s, params.body_inertia_kgm2, law.kd)
        raise ValueError(msg)
