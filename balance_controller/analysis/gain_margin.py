"""The gain margin of K_f, (26)-(30), with the corrected p1' of (27)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from balance_controller.analysis.linear import characteristic_polynomial
from balance_controller.analysis.operating_point import Load, LoopGains, loop_coefficients
from biped_common.model.params import PlaneParams


@dataclass(frozen=True)
class GainMargin:
    """The gain margin of K_f, (26)-(30).

    Attributes:
        p3: I*l.
        p20: -I.
        p21: K_d*l.
        p1_prime: (C_f + K_p - (1 - rho)*C_g)*l (corrected (27)).
        p0_prime: C_g - C_f.
        omega_0_radps: phase-crossover frequency (29); NaN when H has none (p1' <= 0 or
            K_d <= 0: the loop is then unstable for every K_f > 0).
        abs_h_omega_0: |H(j omega_0)| (30); inf when there is no crossover.
        kf_critical: 1/|H(j omega_0)|, the K_f at which the loop loses stability (0 when
            no K_f > 0 is stable).
        gain_margin: -log10(K_f |H(j omega_0)|) (28): > 0 stable, < 0 unstable; +inf for
            K_f = 0 with a crossover, -inf without one, NaN for K_f < 0 (undefined).
    """

    p3: float
    p20: float
    p21: float
    p1_prime: float
    p0_prime: float
    omega_0_radps: float
    abs_h_omega_0: float
    kf_critical: float
    gain_margin: float


def open_loop_h(margin: GainMargin, s: complex) -> complex:
    """Evaluate H(s) of (27) directly (used to check (30)).

    Args:
        margin: the coefficients of H.
        s: complex frequency.

    Returns:
        H(s).
    """
    num = margin.p20 * s**2 + margin.p0_prime
    den = margin.p3 * s**3 + margin.p21 * s**2 + margin.p1_prime * s
    return complex(num / den)


def gain_margin(params: PlaneParams, gains: LoopGains, load: Load, rho: float) -> GainMargin:
    """Return the gain margin of K_f, eqs. (26)-(30) with the corrected p1'.

    Args:
        params: model parameters.
        gains: loop gains.
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.

    Returns:
        The margin and its ingredients.
    """
    p3, _, p1_prime, _ = characteristic_polynomial(params, gains, load, rho)
    c_f, c_g, _ = loop_coefficients(params, gains, load)
    p20 = -params.body_inertia_kgm2
    p21 = gains.kd * params.foot_half_length_m
    p0_prime = c_g - c_f
    if p1_prime > 0.0 and p21 > 0.0:
        omega_0 = math.sqrt(p1_prime / p3)
        abs_h = p3 * p0_prime / (p21 * p1_prime) - p20 / p21
        kf_critical = 1.0 / abs_h
    else:
        omega_0, abs_h, kf_critical = math.nan, math.inf, 0.0
    if gains.kf < 0.0:
        margin = math.nan
    elif math.isinf(abs_h):
        margin = -math.inf
    elif gains.kf == 0.0:
        margin = math.inf
    else:
        margin = -math.log10(gains.kf * abs_h)
    return GainMargin(
        p3=p3,
        p20=p20,
        p21=p21,
        p1_prime=p1_prime,
        p0_prime=p0_prime,
        omega_0_radps=omega_0,
        abs_h_omega_0=abs_h,
        kf_critical=kf_critical,
        gain_margin=margin,
    )
