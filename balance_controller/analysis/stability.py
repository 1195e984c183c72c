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
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from balance_controller.control_law.laws import BalanceLaw
from biped_common.model.dynamics import slope_load, stationary_angle_rad
from biped_common.model.params import PlaneParams
from biped_common.validation import check_finite, check_non_negative, check_positive


def _check_finite(name: str, value: float) -> float:
    """`check_finite` of any value float() accepts (the analysis takes numpy scalars)."""
    return check_finite(name, float(value))


def _check_rho(rho: float) -> float:
    rho = float(rho)
    if rho not in (0.0, 1.0):
        msg = f'rho must be 0 (law (1), no gravity compensation) or 1 (law (2)), got {rho!r}'
        raise ValueError(msg)
    return rho


@dataclass(frozen=True)
class LoopGains:
    """Gains of laws (1)/(2)/(19)/(22) in force units (the integral is of F_H - F_T - F_d).

    Attributes:
        kd: K_d, N·m·s/rad.
        kp: K_p, N·m/rad.
        kf: K_f, N·m/(N·s).
        theta_d_rad: the law's theta_d.
        dalpha_rad: the compensation error of (22) (0 for law (2)).
        fd_n: the setpoint F_d of (19), N.
        gravity_moment_nm: the compensation amplitude G the law uses; None = the model's
            exact M*g*L (only used when rho = 1).
    """

    kd: float
    kp: float
    kf: float
    theta_d_rad: float = 0.0
    dalpha_rad: float = 0.0
    fd_n: float = 0.0
    gravity_moment_nm: float | None = None

    def __post_init__(self) -> None:
        for name in ('kd', 'kp', 'kf', 'theta_d_rad', 'dalpha_rad', 'fd_n'):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name)))
        if self.gravity_moment_nm is not None:
            value = check_non_negative('gravity_moment_nm', float(self.gravity_moment_nm))
            object.__setattr__(self, 'gravity_moment_nm', value)

    def compensation_nm(self, params: PlaneParams) -> float:
        """G, the amplitude of the law's gravity compensation, N·m."""
        if self.gravity_moment_nm is None:
            return params.gravity_moment_nm
        return self.gravity_moment_nm


@dataclass(frozen=True)
class Load:
    """The constant external load of the analysis: a slope (21) plus an optional push.

    Attributes:
        ground_tilt_rad: alpha of eq. (21).
        push_x_n: extra force on the body CoM along +x, N.
        push_z_n: extra force on the body CoM along +z (up), N.
    """

    ground_tilt_rad: float = 0.0
    push_x_n: float = 0.0
    push_z_n: float = 0.0

    def __post_init__(self) -> None:
        for name in ('ground_tilt_rad', 'push_x_n', 'push_z_n'):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name)))

    def forces_n(self, params: PlaneParams) -> tuple[float, float]:
        """Return (F_x, F_y) on the body CoM, N (eq. (21) plus the push)."""
        fx, fy = slope_load(
            math.sin, math.cos, params.body_mass_kg, params.gravity_mps2, self.ground_tilt_rad
        )
        return fx + self.push_x_n, fy + self.push_z_n


def _check_params(params: PlaneParams) -> PlaneParams:
    if not isinstance(params, PlaneParams):
        msg = f'params must be a PlaneParams, got {type(params).__name__}'
        raise ValueError(msg)
    if params.ankle_height_m != 0.0:
        msg = (
            f'the linear analysis assumes the ankle on the sole (h = 0, as the paper), '
            f'got ankle_height_m = {params.ankle_height_m}'
        )
        raise ValueError(msg)
    return params


def _point(
    params: PlaneParams, load: Load, fd_n: float = 0.0
) -> tuple[float, float, float]:
    """Return (F_x, F_y, theta_f) of the operating point (theta_f: the model's eq. (12))."""
    _check_params(params)
    fx, fy = load.forces_n(params)
    theta_f = stationary_angle_rad(
        params,
        load.ground_tilt_rad,
        push_x_n=load.push_x_n,
        push_z_n=load.push_z_n,
        fh_minus_ft_n=fd_n,
    )
    return fx, fy, theta_f


@dataclass(frozen=True)
class Equilibrium:
    """The stationary state (11) of the loop.

    Attributes:
        theta_rad: theta_f of (12).
        tau_f_ns: the integral state at rest, N·s.
        torque_nm: the ankle torque at rest, l*F_d (0 for F_d = 0: F_H = F_T).
    """

    theta_rad: float
    tau_f_ns: float
    torque_nm: float


def equilibrium(params: PlaneParams, gains: LoopGains, load: Load, rho: float) -> Equilibrium:
    """Return the equilibrium (11) for law (2)/(22) (rho = 1) or law (1) (rho = 0).

    At rest d tau_f/dt = tau/l - F_d = 0, so the torque is ``l*F_d`` (zero for laws (1),
    (2), (22)) and (3) gives (12) whatever rho; the integral state then balances the
    remaining terms of the law:
    ``tau_f = (l*F_d + K_p*(theta_f - theta_d) + rho*G*sin(theta_f - dalpha)) / K_f``.

    Args:
        params: model parameters (the foot mass and inertia do not enter).
        gains: loop gains (K_f must be nonzero for an equilibrium to exist).
        load: the constant external load.
        rho: 1 with gravity compensation, 0 without.

    Returns:
        The equilibrium.
    """
    rho = _check_rho(rho)
    _, _, theta_f = _point(params, load, gains.fd_n)
    if gains.kf == 0.0:
        msg = 'K_f = 0: the integral state has no equilibrium (eq. (11) divides by K_f)'
        raise ValueError(msg)
    torque = params.foot_half_length_m * gains.fd_n
    comp = rho * gains.compensation_nm(params) * math.sin(theta_f - gains.dalpha_rad)
    tau_f = (torque + gains.kp * (theta_f - gains.theta_d_rad) + comp) / gains.kf
    return Equilibrium(theta_rad=theta_f, tau_f_ns=tau_f, torque_nm=torque)


def _coefficients(
    params: PlaneParams, gains: LoopGains, load: Load
) -> tuple[float, float, float]:
    """Return (C_f, C_g, C_comp) of (14) at theta_f (C_comp: the compensation's slope)."""
    fx, fy, theta_f = _point(params, load, gains.fd_n)
    length = params.com_distance_m
    c_f = fx * length * math.sin(theta_f) + fy * length * math.cos(theta_f)
    c_g = params.gravity_moment_nm * math.cos(theta_f)
    c_comp = gains.compensation_nm(params) * math.cos(theta_f - gains.dalpha_rad)
    return c_f, c_g, c_comp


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
    rho = _check_rho(rho)
    c_f, c_g, c_comp = _coefficients(params, gains, load)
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
    rho = _check_rho(rho)
    c_f, c_g, c_comp = _coefficients(params, gains, load)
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
    p3, p2, p1, p0 = (_check_finite(f'p{3 - i}', c) for i, c in enumerate(coefficients))
    check_positive('p3', p3)
    return p2 > 0.0 and p1 > 0.0 and p0 > 0.0 and p2 * p1 > p0 * p3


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
    c_f, c_g, _ = _coefficients(params, gains, load)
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
    rho = _check_rho(rho)
    _, _, theta_f = _point(params, load, gains.fd_n)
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
    _check_params(params)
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
    rho = _check_rho(rho)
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
    c_f, c_g, c_comp = _coefficients(params, zero, load)
    inertia, half = params.body_inertia_kgm2, params.foot_half_length_m
    kf = c0 * inertia * half / (c_g - c_f)
    kd = (c2 * inertia * half + kf * inertia) / half
    kp = c1 * inertia - c_f - rho * c_comp + c_g
    return LoopGains(kd=kd, kp=kp, kf=kf, theta_d_rad=theta_d_rad)
