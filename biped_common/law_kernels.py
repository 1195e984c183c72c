"""The law's arithmetic (floats or numpy arrays), shared by the model's stepper and the law."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import numpy.typing as npt

#: A float or a numpy array of floats: these lines run on both (one lane or a batch); a
#: call is all floats or arrays and floats (an array wins).
Real = TypeVar('Real', float, npt.NDArray[np.float64])


def constant_torque_coefficients(torque_nm: float) -> tuple[float, ...]:
    """`law_torque` constants of an open-loop constant torque (used by `PlanePlant`)."""
    return (torque_nm, 0.0, 0.0, 0.0, 0.0, 0.0)


def law_torque(s: Real, c: Real, theta: Real, omega: Real, integral: Real,
               coeffs: tuple[float, ...]) -> Real:
    """Torque of the law, floats or numpy arrays (s, c: sin and cos of theta), N·m."""
    b0, kd, kp, kf, gs, gc = coeffs
    torque: Real = b0 - kd * omega - kp * theta + kf * integral - gs * s + gc * c
    return torque


def force_error(diff: Real, fd_n: Real) -> Real:
    """Integrand of laws (1), (2), (19), (22): ``F_H - F_T - F_d`` (diff = F_H - F_T), N."""
    return diff - fd_n


def cop_error(diff: Real, total: Real, half_length_m: Real, pd_m: Real) -> Real:
    """Integrand of law (20): ``P_d - P_CoP``, m.

    With eq. (16), ``P_CoP = l (F_T - F_H) / (F_T + F_H) = -l diff / total``.
    """
    return pd_m + half_length_m * diff / total
