"""The law's arithmetic (floats or numpy arrays), shared by the model's stepper and the law."""

from __future__ import annotations

from typing import Any


def constant_torque_coefficients(torque_nm: float) -> tuple[float, ...]:
    """`law_torque` constants of an open-loop constant torque (used by `PlanePlant`)."""
    return (torque_nm, 0.0, 0.0, 0.0, 0.0, 0.0)


def law_torque(s: Any, c: Any, theta: Any, omega: Any, integral: Any, coeffs: tuple) -> Any:
    """Torque of the law, floats or numpy arrays (s, c: sin and cos of theta), N·m."""
    b0, kd, kp, kf, gs, gc = coeffs
    return b0 - kd * omega - kp * theta + kf * integral - gs * s + gc * c


def force_error(diff: Any, fd_n: Any) -> Any:
    """Integrand of laws (1), (2), (19), (22): ``F_H - F_T - F_d`` (diff = F_H - F_T), N."""
    return diff - fd_n


def cop_error(diff: Any, total: Any, half_length_m: Any, pd_m: Any) -> Any:
    """Integrand of law (20): ``P_d - P_CoP``, m.

    With eq. (16), ``P_CoP = l (F_T - F_H) / (F_T + F_H) = -l diff / total``.
    """
    return pd_m + half_length_m * diff / total
