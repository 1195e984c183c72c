"""The linear analysis' inputs and its operating point: gains, load, equilibrium (11)-(12).

The loop's gains in force units (`LoopGains`), the constant load (`Load`), the stationary
state (`equilibrium`) and the coefficients of (14) at it (`loop_coefficients`) that the
linearisation (`linear`) and the gain margin (`gain_margin`) start from. The paper's
errata these follow: balance_controller/analysis/stability.py's docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from biped_common.model.dynamics import slope_load, stationary_angle_rad
from biped_common.model.params import PlaneParams
from biped_common.validation import check_finite, check_non_negative


def check_number(name: str, value: float) -> float:
    """`check_finite` of any value float() accepts (the analysis takes numpy scalars).

    Raises:
        ValueError: naming the field: not a number float() takes, or not finite.
    """
    return check_finite(name, float(value))


def check_rho(rho: float) -> float:
    """Return rho as a float if it is 0 (law (1)) or 1 (gravity compensation), else raise.

    Raises:
        ValueError: any other value.
    """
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
            object.__setattr__(self, name, check_number(name, getattr(self, name)))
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
            object.__setattr__(self, name, check_number(name, getattr(self, name)))

    def forces_n(self, params: PlaneParams) -> tuple[float, float]:
        """Return (F_x, F_y) on the body CoM, N (eq. (21) plus the push)."""
        fx, fy = slope_load(
            math.sin, math.cos, params.body_mass_kg, params.gravity_mps2, self.ground_tilt_rad
        )
        return fx + self.push_x_n, fy + self.push_z_n


def check_linear_params(params: PlaneParams) -> PlaneParams:
    """Return `params` if the linear analysis applies to them (the ankle on the sole).

    Raises:
        ValueError: not a PlaneParams, or ankle_height_m other than 0.
    """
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


def operating_point(
    params: PlaneParams, load: Load, fd_n: float = 0.0
) -> tuple[float, float, float]:
    """Return (F_x, F_y, theta_f) of the operating point (theta_f: the model's eq. (12))."""
    check_linear_params(params)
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
    rho = check_rho(rho)
    _, _, theta_f = operating_point(params, load, gains.fd_n)
    if gains.kf == 0.0:
        msg = 'K_f = 0: the integral state has no equilibrium (eq. (11) divides by K_f)'
        raise ValueError(msg)
    torque = params.foot_half_length_m * gains.fd_n
    comp = rho * gains.compensation_nm(params) * math.sin(theta_f - gains.dalpha_rad)
    tau_f = (torque + gains.kp * (theta_f - gains.theta_d_rad) + comp) / gains.kf
    return Equilibrium(theta_rad=theta_f, tau_f_ns=tau_f, torque_nm=torque)


def loop_coefficients(
    params: PlaneParams, gains: LoopGains, load: Load
) -> tuple[float, float, float]:
    """Return (C_f, C_g, C_comp) of (14) at theta_f (C_comp: the compensation's slope)."""
    fx, fy, theta_f = operating_point(params, load, gains.fd_n)
    length = params.com_distance_m
    c_f = fx * length * math.sin(theta_f) + fy * length * math.cos(theta_f)
    c_g = params.gravity_moment_nm * math.cos(theta_f)
    c_comp = gains.compensation_nm(params) * math.cos(theta_f - gains.dalpha_rad)
    return c_f, c_g, c_comp
