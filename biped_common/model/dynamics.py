"""Equations of motion of the body-on-foot model, written once for floats and numpy arrays.

Every function takes the sines and cosines already computed (``math`` on the scalar path,
``numpy`` for a batch of lanes) and does plain arithmetic on the rest, so the same lines
serve `PlanePlant`, `simulate` and `simulate_batch` with floats or numpy arrays.

Frame: ground frame, x along the sole toward the toe, z normal to the sole, up. Angles
are positive in the sense that tips the body toward the toe (from +z toward +x).

External load on the body CoM (paper eq. 3-4): ``fx`` along +x, ``fy`` along +z. The
slope of eq. (21) is ``fx = M g sin(alpha)``, ``fy = M g (1 - cos(alpha))`` (plus any push);
the foot's own weight stays ``m g`` along -z as in eq. (5) (the slope is modelled, as in the
paper, by its equivalent force on the body).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, TypeVar, overload

import numpy as np
import numpy.typing as npt

from biped_common.model.params import PlaneParams

#: A float or a numpy array of floats: these lines run on both (one lane or a batch). The
#: constants tuples (`model_constants`) are typed for the scalar path (floats); a batch
#: passes per-lane arrays among them, with the same arithmetic.
Real = TypeVar('Real', float, npt.NDArray[np.float64])

#: Index of each entry of the constants tuple returned by `model_constants`.
CONSTANT_NAMES = (
    'M', 'L', 'I', 'm', 'l', 'h', 'g', 'foot_com_h', 'foot_inertia',
    'ML', 'Mg', 'mg', 'inv_I', 'inv_l',
)


def model_constants(params: PlaneParams) -> tuple[float, ...]:
    """Return the constants tuple the dynamics functions take (order: CONSTANT_NAMES)."""
    mass = params.body_mass_kg
    length = params.com_distance_m
    g = params.gravity_mps2
    return (
        mass, length, params.body_inertia_kgm2, params.foot_mass_kg,
        params.foot_half_length_m, params.ankle_height_m, g, params.foot_com_height_m,
        params.foot_inertia_about_com_kgm2,
        mass * length, mass * g, params.foot_mass_kg * g,
        1.0 / params.body_inertia_kgm2, 1.0 / params.foot_half_length_m,
    )


def flat_constants(k: tuple[float, ...]) -> tuple[float, ...]:
    """The subset of the constants `flat_dynamics` takes: (L, h, ML, Mg, mg, 1/I, 1/l)."""
    return (k[1], k[5], k[9], k[10], k[11], k[12], k[13])


def slope_load(sin: Callable[[Real], Real], cos: Callable[[Real], Real], mass_kg: Real, g: Real,
               alpha: Real) -> tuple[Real, Real]:
    """Eq. (21): the body load (fx, fy) equivalent to a ground tilted by alpha, N."""
    weight = mass_kg * g
    return weight * sin(alpha), weight * (1.0 - cos(alpha))


@overload
def flat_dynamics(
    s: Real, c: Real, omega: Real, tau: Real, fx: Real, fy: Real, k: tuple[float, ...],
    reactions: Literal[True] = True,
) -> tuple[Real, Real, Real, Real]: ...


@overload
def flat_dynamics(
    s: Real, c: Real, omega: Real, tau: Real, fx: Real, fy: Real, k: tuple[float, ...],
    reactions: bool,
) -> tuple[Real, Real, Real | None, Real | None]: ...


def flat_dynamics(
    s: Real, c: Real, omega: Real, tau: Real, fx: Real, fy: Real, k: tuple[float, ...],
    reactions: bool = True,
) -> tuple[Real, Real, Real | None, Real | None]:
    """Body acceleration and ground reactions while both edges hold (eqs. 3-5, with h).

    Args:
        s: sin(theta), theta the ankle angle.
        c: cos(theta).
        omega: ankle angular velocity, rad/s.
        tau: ankle torque on the body, N·m.
        fx: external force on the body CoM along +x, N.
        fy: external force on the body CoM along +z, N.
        k: `flat_constants` of the model constants (a short tuple: fewer to unpack).
        reactions: if False, only theta'' and F_H - F_T are computed (total and
            tangential are None): the cheap form for RK4 stages that need no more.

    Returns:
        (ddtheta, diff, total, tangential): rad/s²; ``diff = F_H - F_T`` and
        ``total = F_H + F_T`` in N (`edge_forces` turns them into F_H, F_T); the friction
        along +x, N. Reactions are bilateral here (may be negative); the caller decides
        the contact.
    """
    length, h, ml, mg_body, mg_foot, inv_i, inv_l = k
    ddtheta = ((mg_body - fy) * length * s + fx * length * c + tau) * inv_i  # eq. (3)
    if not reactions and isinstance(h, float) and h == 0.0:
        return ddtheta, tau * inv_l, None, None
    w2 = omega * omega
    f_x = ml * (ddtheta * c - w2 * s) - fx                              # eq. (4)
    f_y = mg_body - ml * (ddtheta * s + w2 * c) - fy
    # Foot moment balance about the ankle (eq. 5 with h): l (F_H - F_T) = tau + h f_x.
    diff = (tau + h * f_x) * inv_l
    if not reactions:
        return ddtheta, diff, None, None
    return ddtheta, diff, mg_foot + f_y, f_x


def edge_forces(diff: Real, total: Real) -> tuple[Real, Real]:
    """(F_H, F_T) from their difference and sum, N (eq. 5)."""
    return 0.5 * (total + diff), 0.5 * (total - diff)


def pivot_dynamics(
    s: Real,
    c: Real,
    sp: Real,
    cp: Real,
    omega: Real,
    dphi: Real,
    tau: Real,
    fx: Real,
    fy: Real,
    pivot_x: Real,
    k: tuple[float, ...],
) -> tuple[Real, Real, Real, Real]:
    """Accelerations and pivot reaction while the foot rotates about one edge (2 DOF).

    Coordinates: phi, the foot angle about the pivot edge at ``x = pivot_x`` (+l: toe,
    -l: heel), and beta = theta + phi, the body angle to the ground normal. Lagrange's
    equations with the ankle at (-pivot_x, h) and the foot CoM at (-pivot_x, zc) in the
    foot frame (relative to the pivot) give
    ``[[M11, M12], [M12, I]] [phi'', beta''] = [Q_phi - M s beta'^2, Q_beta + M s phi'^2]``
    with ``M11 = M |u|^2 + m |c|^2 + I_foot``, ``M12 = M u.b``, ``s = u x b``, u the
    pivot-to-ankle vector, b the ankle-to-CoM vector; the joint torque enters as -tau on
    phi and +tau on beta.

    Arguments: s, c are sin and cos of theta, sp, cp those of phi; omega and dphi the
    rates; tau, fx, fy as in `flat_dynamics`, k the full `model_constants`; pivot_x the
    pivot edge's x (+l toe, -l heel).

    Returns:
        (ddtheta, ddphi, pivot_normal, tangential): theta'' and phi'' in rad/s², the normal
        reaction at the pivot edge and the friction along +x, N.
    """
    mass, length, inertia, foot_m, _, h, _, zc, foot_i, _, mg_body, mg_foot, _, _ = k
    sb = s * cp + c * sp                                                # beta = theta + phi
    cb = c * cp - s * sp
    ux = h * sp - pivot_x * cp
    uz = pivot_x * sp + h * cp
    wx = zc * sp - pivot_x * cp
    wz = pivot_x * sp + zc * cp
    bx = length * sb
    bz = length * cb
    fbz = fy - mg_body
    dbeta = omega + dphi
    cross = ux * bz - uz * bx
    m11 = mass * (pivot_x * pivot_x + h * h) + foot_m * (pivot_x * pivot_x + zc * zc) + foot_i
    m12 = mass * (ux * bx + uz * bz)
    q_phi = fx * uz - fbz * ux + mg_foot * wx - tau - mass * cross * dbeta * dbeta
    q_beta = fx * bz - fbz * bx + tau + mass * cross * dphi * dphi
    inv_det = 1.0 / (m11 * inertia - m12 * m12)
    ddphi = (inertia * q_phi - m12 * q_beta) * inv_det
    ddbeta = (m11 * q_beta - m12 * q_phi) * inv_det
    dphi2 = dphi * dphi
    dbeta2 = dbeta * dbeta
    tangential = (
        mass * (ddphi * uz - dphi2 * ux + ddbeta * bz - dbeta2 * bx)
        + foot_m * (ddphi * wz - dphi2 * wx)
        - fx
    )
    normal = (
        -mass * (ddphi * ux + dphi2 * uz + ddbeta * bx + dbeta2 * bz)
        - foot_m * (ddphi * wx + dphi2 * wz)
        - fbz
        + mg_foot
    )
    return ddbeta - ddphi, ddphi, normal, tangential


def landing_omega(
    s: Real, c: Real, sp: Real, cp: Real, omega: Real, dphi: Real, pivot_x: Real,
    k: tuple[float, ...],
) -> Real:
    """Ankle velocity just after an inelastic landing back to flat.

    The landing impulses act on the foot only; the ankle passes no impulsive moment, so
    the body's angular momentum about the ankle, ``M12 phi' + I beta'``, is conserved and
    the foot stops: ``theta'+ = (M12 phi' + I (theta' + phi')) / I``. Arguments as
    `pivot_dynamics` (s, c: theta; sp, cp: phi).
    """
    _, _, inertia, _, _, h, _, _, _, ml, _, _, inv_i, _ = k
    ux = h * sp - pivot_x * cp
    uz = pivot_x * sp + h * cp
    m12 = ml * (ux * (s * cp + c * sp) + uz * (c * cp - s * sp))
    omega_after: Real = (m12 * dphi + inertia * (omega + dphi)) * inv_i
    return omega_after


def stationary_angle_rad(
    params: PlaneParams,
    ground_tilt_rad: float,
    push_x_n: float = 0.0,
    push_z_n: float = 0.0,
    fh_minus_ft_n: float = 0.0,
) -> float:
    """Stationary ankle angle of the closed loop (eq. 12, generalised to h and F_d).

    At a stationary state the integral term forces ``F_H - F_T = F_d`` (0 for law (2)),
    so with the foot flat ``tau = l F_d + h F_x`` (eq. 5 with f_x = -F_x), and the body is
    in equilibrium: ``(M g - F_y) L sin(theta) + F_x L cos(theta) + tau = 0``. With
    ``h = 0`` and ``F_d = 0`` this is eq. (12), ``tan(theta) = -F_x / (M g - F_y)``, and
    on a slope ``theta = -alpha``. The law's gains and gravity compensation do not enter.

    Args:
        params: model parameters.
        ground_tilt_rad: slope alpha of eq. (21), rad.
        push_x_n: extra force on the body CoM along +x, N.
        push_z_n: extra force on the body CoM along +z (up), N.
        fh_minus_ft_n: the setpoint F_d of law (19), N.

    Returns:
        The stationary theta, rad (the solution nearest upright).

    Raises:
        ValueError: non-finite input, or no stationary posture exists (the load's moment
            cannot be balanced by gravity at any angle, or the body would be pulled up).
    """
    values = {
        'ground_tilt_rad': ground_tilt_rad,
        'push_x_n': push_x_n,
        'push_z_n': push_z_n,
        'fh_minus_ft_n': fh_minus_ft_n,
    }
    for name, value in values.items():
        if not math.isfinite(value):
            msg = f'{name} must be finite, got {value}'
            raise ValueError(msg)
    fx, fy = slope_load(math.sin, math.cos, params.body_mass_kg, params.gravity_mps2,
                        ground_tilt_rad)
    fx += push_x_n
    fy += push_z_n
    length = params.com_distance_m
    a = (params.body_mass_kg * params.gravity_mps2 - fy) * length
    if a <= 0.0:
        msg = f'the vertical load ({fy:.6g} N up) cancels the weight: no upright stationary state'
        raise ValueError(msg)
    b = fx * length
    tau = params.foot_half_length_m * fh_minus_ft_n + params.ankle_height_m * fx
    radius = math.hypot(a, b)
    ratio = -tau / radius
    if abs(ratio) > 1.0:
        msg = f'no stationary angle: the moment {tau:.6g} N·m exceeds the gravity moment'
        raise ValueError(msg)
    return math.asin(ratio) - math.atan2(b, a)
