"""Equilibrium (11)-(12), linearised loop (24), Routh-Hurwitz and the gain margin (25)-(30).

Everything here is derived from the paper's eqs. 3-5 with its errata (docs/conventions.md)
and two more found while deriving (see docs/analysis.md):

* (6) is ``F_H - F_T = tau / l``; the integral state obeys ``d tau_f/dt = tau / l``.
* (24) row 3, column 1 is ``-(rho*C_g + K_p)/l`` (printed ``(rho*C_g - K_p)/l``, which
  contradicts (13) for rho = 1 and does not give (25)).
* (27) ``p1' = (C_f + K_p - (1 - rho)*C_g)*l``, the factor l that (25) carries.
* (30) is correct as printed once p1' carries l:
  ``|H(j w0)| = p3*p0'/(p21*p1') - p20/p21`` with ``p20 = -I``.

The law's compensation error dalpha of (22) (and a compensation amplitude G other than
M*g*L) enters through ``C_comp = G*cos(theta_f - dalpha)`` in place of the compensation's
C_g; with dalpha = 0 and G = M*g*L the paper's expressions are recovered exactly. A
setpoint F_d of (19) only moves the equilibrium (the torque at rest is l*F_d).

Each part has its module: the inputs and the operating point (`operating_point`), the
linearised loop and pole placement (`linear`), the gain margin (`gain_margin`); this one
runs them together for a report (`analyze`, `analyze_law`) and re-exports their names.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from balance_controller.analysis.gain_margin import GainMargin, gain_margin, open_loop_h
from balance_controller.analysis.linear import (
    characteristic_polynomial,
    linearized_matrix,
    open_loop_matrices,
    pole_placement_gains,
    routh_hurwitz_stable,
)
from balance_controller.analysis.operating_point import (
    Equilibrium,
    Load,
    LoopGains,
    check_linear_params,
    check_rho,
    equilibrium,
    operating_point,
)
from balance_controller.control_law.laws import BalanceLaw
from biped_common.model.params import PlaneParams

__all__ = [
    'Equilibrium',
    'GainMargin',
    'LawLoop',
    'Load',
    'LoopGains',
    'StabilityReport',
    'analyze',
    'analyze_law',
    'characteristic_polynomial',
    'equilibrium',
    'gain_margin',
    'linearized_matrix',
    'loop_from_law',
    'open_loop_h',
    'open_loop_matrices',
    'pole_placement_gains',
    'routh_hurwitz_stable',
]


@dataclass(frozen=True)
class StabilityReport:
    """Everything `biped-balance analyze` prints for one rho.

    Attributes:
        rho: 1 (law (2), gravity compensation) or 0 (law (1)).
        theta_eq: theta_f, rad.
        tau_f_eq: the integral state at rest, N·s (NaN when K_f = 0).
        p3: I*l.
        p2: K_d*l - K_f*I.
        p1: (C_f + K_p - (1 - rho)*C_g)*l.
        p0: K_f*(C_g - C_f).
        routh_stable: Routh-Hurwitz verdict of (25).
        eigenvalues: roots of (25) as (real, imag) pairs.
        omega_0: phase-crossover frequency, rad/s.
        abs_h_omega_0: |H(j omega_0)|.
        gain_margin: -log10(K_f |H(j omega_0)|).
        kf_critical: 1/|H(j omega_0)|.
    """

    rho: float
    theta_eq: float
    tau_f_eq: float
    p3: float
    p2: float
    p1: float
    p0: float
    routh_stable: bool
    eigenvalues: tuple[tuple[float, float], ...]
    omega_0: float
    abs_h_omega_0: float
    gain_margin: float
    kf_critical: float

    def to_dict(self) -> dict[str, object]:
        """Return the report as a JSON-friendly dict."""
        out = asdict(self)
        out['eigenvalues'] = [list(pair) for pair in self.eigenvalues]
        return out


def analyze(params: PlaneParams, gains: LoopGains, load: Load, rho: float) -> StabilityReport:
    """Run the whole Sec. 2.3 / Sec. 5 analysis for one law.

    Args:
        params: model parameters.
        gains: loop gains.
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.

    Returns:
        The report.
    """
    rho = check_rho(rho)
    _, _, theta_f = operating_point(params, load, gains.fd_n)
    tau_f = equilibrium(params, gains, load, rho).tau_f_ns if gains.kf != 0.0 else math.nan
    coeffs = characteristic_polynomial(params, gains, load, rho)
    roots = np.roots(coeffs)
    roots = roots[np.lexsort((roots.imag, roots.real))]
    margin = gain_margin(params, gains, load, rho)
    return StabilityReport(
        rho=rho,
        theta_eq=float(theta_f),
        tau_f_eq=float(tau_f),
        p3=coeffs[0],
        p2=coeffs[1],
        p1=coeffs[2],
        p0=coeffs[3],
        routh_stable=routh_hurwitz_stable(coeffs),
        eigenvalues=tuple((float(r.real), float(r.imag)) for r in roots),
        omega_0=margin.omega_0_radps,
        abs_h_omega_0=margin.abs_h_omega_0,
        gain_margin=margin.gain_margin,
        kf_critical=margin.kf_critical,
    )


@dataclass(frozen=True)
class LawLoop:
    """A `BalanceLaw` seen by the linear analysis.

    Attributes:
        gains: the law's gains in force units.
        rho: 1 if the law compensates gravity, 0 for law (1).
        integral_scale: the law's integral per unit of the force-unit integral tau_f
            (1 for the force forms; ``l / (F_T + F_H)`` at rest for the CoP form (20),
            since ``P_CoP = -tau / (F_T + F_H)`` and ``F_H - F_T = tau / l``).
    """

    gains: LoopGains
    rho: float
    integral_scale: float


def loop_from_law(law: BalanceLaw, params: PlaneParams, load: Load) -> LawLoop:
    """Map a `BalanceLaw` of the control core onto the analysis' force-unit loop.

    The CoP form (20) integrates ``P_d - P_CoP = tau / (F_T + F_H)`` (P_d = 0), which to
    first order is ``(l / T) * (F_H - F_T)`` with ``T = m g + M g - F_y`` the normal force
    at rest: its K_f is the force-unit ``K_f * l / T`` (the K_w of docs/conventions.md, taken at the
    operating point). Saturation and anti-windup are ignored (the analysis is linear).

    Args:
        law: the law.
        params: model parameters.
        load: the constant external load.

    Returns:
        The force-unit loop.
    """
    if not isinstance(law, BalanceLaw):
        msg = f'law must be a BalanceLaw, got {type(law).__name__}'
        raise ValueError(msg)
    check_linear_params(params)
    scale = 1.0
    if law.kind.cop_form:
        if law.pd_m != 0.0:
            msg = f'the linear analysis of law (20) needs P_d = 0, got pd_m = {law.pd_m}'
            raise ValueError(msg)
        _, fy = load.forces_n(params)
        total = params.foot_mass_kg * params.gravity_mps2 + (
            params.body_mass_kg * params.gravity_mps2 - fy
        )
        if total <= 0.0:
            msg = f'no normal force at rest ({total:.6g} N): law (20) has no CoP to integrate'
            raise ValueError(msg)
        scale = params.foot_half_length_m / total
    rho = 1.0 if law.kind.gravity_compensated else 0.0
    gains = LoopGains(
        kd=law.kd,
        kp=law.kp,
        kf=law.kf * scale,
        theta_d_rad=law.theta_d_rad,
        dalpha_rad=law.dalpha_rad,
        fd_n=law.fd_n,
        gravity_moment_nm=law.gravity_moment_nm,
    )
    return LawLoop(gains=gains, rho=rho, integral_scale=scale)


def analyze_law(params: PlaneParams, law: BalanceLaw, load: Load) -> StabilityReport:
    """Run `analyze` for a control-core `BalanceLaw`, reporting in the law's own units.

    ``tau_f_eq`` is the law's integral at rest (N·s, or m·s for the CoP form), and
    ``abs_h_omega_0`` and ``kf_critical`` are in the law's K_f units (for the CoP form
    |H| is multiplied and K_f,crit divided by K_w = l / (F_H + F_T)), so that
    ``gain_margin == -log10(law.kf * abs_h_omega_0)`` and ``kf_critical == 1 / abs_h_omega_0``
    hold for every kind; the gain margin is a ratio and needs no conversion.

    Args:
        params: model parameters.
        law: the law (kinds no-gc, gc, gc-cop).
        load: the constant external load.

    Returns:
        The report.
    """
    loop = loop_from_law(law, params, load)
    report = analyze(params, loop.gains, load, loop.rho)
    if loop.integral_scale == 1.0:
        return report
    return replace(
        report,
        tau_f_eq=report.tau_f_eq * loop.integral_scale,
        abs_h_omega_0=report.abs_h_omega_0 * loop.integral_scale,
        kf_critical=report.kf_critical / loop.integral_scale,
    )
