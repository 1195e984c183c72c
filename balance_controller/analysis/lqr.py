"""LQR design of (K_d, K_p, K_f) on the linearised loop, as in the paper's Sec. 4.3."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from balance_controller.analysis.stability import (
    Load,
    LoopGains,
    linearized_matrix,
    open_loop_matrices,
)
from biped_common.model.params import PlaneParams

#: Sec. 4.3: P = diag[1000, 1, 1] on (theta, dtheta, tau_f), Q = 30 on the torque.
PAPER_STATE_WEIGHTS: tuple[float, float, float] = (1000.0, 1.0, 1.0)
PAPER_INPUT_WEIGHT: float = 30.0


@dataclass(frozen=True)
class LqrResult:
    """LQR gains and the closed loop they give.

    Attributes:
        kd: K_d, N·m·s/rad.
        kp: K_p, N·m/rad.
        kf: K_f, N·m/(N·s) (force units: the integral is of F_H - F_T).
        closed_loop_eigenvalues: eigenvalues of (24) with these gains, (real, imag).
    """

    kd: float
    kp: float
    kf: float
    closed_loop_eigenvalues: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict[str, object]:
        """Return the result as a JSON-friendly dict."""
        return {
            'Kd': self.kd,
            'Kp': self.kp,
            'Kf': self.kf,
            'closed_loop_eigenvalues': [list(p) for p in self.closed_loop_eigenvalues],
        }


def _weights(state_weights: Sequence[float], input_weight: float) -> tuple[np.ndarray, float]:
    weights = [float(w) for w in state_weights]
    if len(weights) != 3:
        msg = f'state_weights needs 3 values (theta, dtheta, tau_f), got {len(weights)}'
        raise ValueError(msg)
    for i, w in enumerate(weights):
        if not math.isfinite(w) or w < 0.0:
            msg = f'state weight {i} must be finite and >= 0, got {w!r}'
            raise ValueError(msg)
    if weights[0] == 0.0:
        msg = 'the theta weight must be > 0 (theta must be observable in the cost)'
        raise ValueError(msg)
    r = float(input_weight)
    if not math.isfinite(r) or r <= 0.0:
        msg = f'input_weight must be finite and > 0, got {input_weight!r}'
        raise ValueError(msg)
    return np.diag(weights), r


def lqr_gains(
    params: PlaneParams,
    load: Load,
    rho: float = 1.0,
    state_weights: Sequence[float] = PAPER_STATE_WEIGHTS,
    input_weight: float = PAPER_INPUT_WEIGHT,
    dalpha_rad: float = 0.0,
) -> LqrResult:
    """Return the LQR gains for the state (xi_1, xi_2, xi_3) = (theta, dtheta, tau_f) errors.

    Minimises ``integral(x' P x + Q v^2) dt`` for the plant of `open_loop_matrices`
    (``v`` is the law's feedback part; gravity compensation stays feedforward when
    rho = 1) via ``scipy.linalg.solve_continuous_are``. With ``v = -K x``,
    ``K = [K_p, K_d, -K_f]``.

    Args:
        params: model parameters.
        load: the external load of the linearisation point.
        rho: 1 with gravity compensation (law (2)), 0 without (law (1)).
        state_weights: diagonal of P.
        input_weight: Q.
        dalpha_rad: compensation error of (22).

    Returns:
        The gains and the closed-loop eigenvalues.
    """
    p_matrix, r = _weights(state_weights, input_weight)
    a_matrix, b_matrix = open_loop_matrices(params, load, rho, dalpha_rad)
    x = scipy.linalg.solve_continuous_are(a_matrix, b_matrix, p_matrix, np.array([[r]]))
    k = (b_matrix.T @ x / r).ravel()
    kp, kd, kf = float(k[0]), float(k[1]), float(-k[2])
    gains = LoopGains(kd=kd, kp=kp, kf=kf, dalpha_rad=dalpha_rad)
    closed = np.linalg.eigvals(linearized_matrix(params, gains, load, rho))
    closed = closed[np.lexsort((closed.imag, closed.real))]
    return LqrResult(
        kd=kd,
        kp=kp,
        kf=kf,
        closed_loop_eigenvalues=tuple((float(e.real), float(e.imag)) for e in closed),
    )
