"""The CoP a torque implies, the torque bounds that keep it in the support polygon, the margin.

The foot's moment balance about the ankle (the model's eq. 5 with the ankle height h):
``l (F_H - F_T) = tau + h f_x``, so the CoP along the sole, from the foot's centre, is

    P = -(tau + h f_x) / F_z

with ``f_x = M L (theta'' cos(theta) - omega^2 sin(theta))`` the horizontal reaction of the
body on the ankle and ``theta'' = (M g L sin(theta) + tau) / I`` (flat foot, no external
load). P is affine in tau:

    P(tau) = -(a tau + b) / F_z,   a = 1 + h M L cos(theta) / I,
                                   b = h M L sin(theta) (M g L cos(theta) / I - omega^2)

The bound of the constrained law keeps ``P(tau)`` inside the support polygon shrunk by a
margin, with the measured vertical force F_z. The slope and pushes are not known to the
controller: they are what the margin is for. Plain Python, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, NamedTuple

from biped_common.model.params import PlaneParams

#: What the `control_law` option accepts: the paper's law (20) alone, or law (20) with the
#: CoP-constrained torque and its anti-windup.
CONTROL_LAWS: Final[tuple[str, str]] = ('paper', 'constrained')

#: Default margin of the constrained law: the polygon shrunk by 10 mm on each side, m.
DEFAULT_COP_MARGIN_M: Final[float] = 0.01

#: Default damping ratio of the constrained law's ankle loop (`damping_gain_nms_per_rad`):
#: overdamped, chosen with the linearised loop (docs/constrained-law.md).
DEFAULT_CONSTRAINED_DAMPING_RATIO: Final[float] = 2.0

#: The largest damping ratio the constrained law accepts.
MAX_CONSTRAINED_DAMPING_RATIO: Final[float] = 10.0

#: Default dead band of the constrained law's added damping, rad/s: the ankle rates of
#: normal balancing (the pilot slope's flattening moves the ankle at 0.11 rad/s) get none.
DEFAULT_CONSTRAINED_DAMPING_DEADBAND_RADPS: Final[float] = 0.2

#: The largest dead band the constrained law accepts, rad/s.
MAX_CONSTRAINED_DAMPING_DEADBAND_RADPS: Final[float] = 10.0


def damping_gain_nms_per_rad(params: PlaneParams, kp: float, ratio: float) -> float:
    """The K_d that gives the ankle loop the damping ratio `ratio`, N·m·s/rad.

    With the gravity compensation cancelling M g L, the law's PD on the ankle angle and the
    body's inertia form ``I theta'' + K_d theta' + K_p theta = ...``: damping ratio
    ``K_d / (2 sqrt(K_p I))``, so ``K_d = 2 ratio sqrt(K_p I)``. 0 for ``K_p <= 0`` (no
    spring to damp relative to) or ``ratio <= 0``.
    """
    if not (kp > 0.0 and ratio > 0.0):
        return 0.0
    return 2.0 * ratio * math.sqrt(kp * params.body_inertia_kgm2)


def damped_rate_radps(omega_radps: float, added_share: float, deadband_radps: float) -> float:
    """The rate the law's K_d multiplies so that the added damping has a dead band.

    The law runs with ``K_d = K_d,law + K_d,added`` (`damping_gain_nms_per_rad`); its
    damping term ``-K_d r`` with this rate ``r`` is ``-K_d,law omega - K_d,added
    dz(omega)``, ``dz`` the dead zone of half width `deadband_radps` (0 inside, continuous
    at its edges): ``r = omega - s clip(omega, -band, band)`` with
    ``s = K_d,added / K_d`` (`added_share`, in [0, 1]). ``s = 0`` returns omega itself.
    """
    if not added_share:
        return omega_radps
    band = deadband_radps
    inside = omega_radps if -band <= omega_radps <= band else math.copysign(band, omega_radps)
    return omega_radps - added_share * inside


class TorqueBounds(NamedTuple):
    """The ankle torques whose implied CoP lies at the polygon's edges, N·m (lo <= hi)."""

    lo_nm: float
    hi_nm: float


@dataclass(frozen=True)
class CopLever:
    """The model's constants of the implied CoP of one plane (see the module docstring).

    Attributes:
        half_length_m: l, the support's half length (foot centre to edge), m.
        h_ml_over_i: h M L / I, dimensionless.
        h_ml: h M L, kg·m².
        mgl_over_i: M g L / I, 1/s².
    """

    half_length_m: float
    h_ml_over_i: float
    h_ml: float
    mgl_over_i: float

    @classmethod
    def of(cls, params: PlaneParams) -> CopLever:
        """The lever of a plane's model."""
        ml = params.body_mass_kg * params.com_distance_m
        h_ml = params.ankle_height_m * ml
        inertia = params.body_inertia_kgm2
        return cls(params.foot_half_length_m, h_ml / inertia, h_ml,
                   params.gravity_moment_nm / inertia)

    def coefficients(self, theta_rad: float, omega_radps: float) -> tuple[float, float]:
        """(a, b) of ``P(tau) = -(a tau + b) / F_z`` at this state."""
        s = math.sin(theta_rad)
        c = math.cos(theta_rad)
        return (1.0 + self.h_ml_over_i * c,
                self.h_ml * s * (self.mgl_over_i * c - omega_radps * omega_radps))

    def implied_cop_m(self, torque_nm: float, theta_rad: float, omega_radps: float,
                      force_z_n: float) -> float:
        """The CoP the torque implies at this state and vertical force, m (NaN if F_z <= 0)."""
        if not force_z_n > 0.0:
            return math.nan
        a, b = self.coefficients(theta_rad, omega_radps)
        return -(a * torque_nm + b) / force_z_n

    def bounds(self, theta_rad: float, omega_radps: float, force_z_n: float,
               margin_m: float = 0.0) -> TorqueBounds:
        """The torques that put the implied CoP at the edges shrunk by `margin_m`.

        With ``margin_m`` 0 these are the no-tip bounds. A force at or below zero gives
        (0, 0): no torque can be transmitted without tipping.
        """
        reach = self.half_length_m - margin_m
        if not force_z_n > 0.0 or reach <= 0.0:
            return TorqueBounds(0.0, 0.0)
        a, b = self.coefficients(theta_rad, omega_radps)
        span = reach * force_z_n
        # P(tau) <= reach  <=>  tau >= (-reach F_z - b) / a; P >= -reach <=> tau <= ...
        return TorqueBounds((-span - b) / a, (span - b) / a)

    def anchored_bounds(self, theta_rad: float, force_z_n: float, margin_m: float,
                        cop_m: float, anchor_nm: float) -> TorqueBounds:
        """The bounds of `bounds`, the CoP anchored on a measurement.

        ``P(tau) = cop_m - a (tau - anchor_nm) / F_z``: the measured CoP `cop_m` is the
        one the torque `anchor_nm` produced (the command whose effect the sample shows:
        two cycles back with the boards' one-cycle latch), and only the model's slope
        ``a`` is used to move it. What the model does not know (the slope's and a push's
        loads, the joints' friction, the foot's own dynamics) is then in the measurement.
        """
        reach = self.half_length_m - margin_m
        if not force_z_n > 0.0 or reach <= 0.0:
            return TorqueBounds(0.0, 0.0)
        gain = force_z_n / (1.0 + self.h_ml_over_i * math.cos(theta_rad))
        return TorqueBounds(anchor_nm + (cop_m - reach) * gain,
                            anchor_nm + (cop_m + reach) * gain)


class PlaneMargin(NamedTuple):
    """One plane's stability margin at one sample.

    Attributes:
        edge_distance_m: the measured CoP's distance to the nearer support edge, m
            (negative outside; NaN when the CoP is not valid).
        headroom_nm: the torque's distance to the no-tip bound on the side it pushes
            towards, N·m (negative beyond it; NaN without a valid force).
        bound_nm: that no-tip bound's magnitude, N·m (NaN without a valid force).
        warning: the tip warning (see `MarginConfig`).
    """

    edge_distance_m: float
    headroom_nm: float
    bound_nm: float
    warning: bool


@dataclass(frozen=True)
class MarginConfig:
    """When the margin warns of a tip, per plane.

    Attributes:
        warn_edge_fraction: warn when the CoP, or the CoP extrapolated `horizon_s` ahead
            at its (filtered) rate, is within this fraction of the half length of an edge
            (0.2: the outer 20 % of the support).
        warn_headroom_fraction: warn when the torque's headroom to the no-tip bound is
            below this fraction of the bound.
        horizon_s: how far ahead the CoP is extrapolated, s (0: not at all).
    """

    warn_edge_fraction: float = 0.2
    warn_headroom_fraction: float = 0.2
    horizon_s: float = 0.1

    def __post_init__(self) -> None:
        """Validate (ValueError naming the field)."""
        h = self.horizon_s
        if (isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h)
                or not 0.0 <= h <= 1.0):
            msg = f'horizon_s must be a number in [0, 1] s, got {h!r}'
            raise ValueError(msg)
        object.__setattr__(self, 'horizon_s', float(h))
        for name in ('warn_edge_fraction', 'warn_headroom_fraction'):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or not 0.0 <= value < 1.0):
                msg = f'{name} must be a number in [0, 1), got {value!r}'
                raise ValueError(msg)
            object.__setattr__(self, name, float(value))


def plane_margin(lever: CopLever, config: MarginConfig, cop_m: float, torque_nm: float,
                 theta_rad: float, force_z_n: float, anchor_nm: float,
                 valid: bool, cop_rate_mps: float = 0.0) -> PlaneMargin:
    """The margin of one plane from this sample's CoP, torque, state and vertical force.

    The no-tip bounds are `CopLever.anchored_bounds` without a margin: `anchor_nm` is the
    torque whose effect the measured CoP shows. `cop_rate_mps` is the CoP's filtered rate
    (the warning extrapolates the CoP `config.horizon_s` ahead with it).
    """
    half = lever.half_length_m
    if not valid or not math.isfinite(cop_m) or not force_z_n > 0.0:
        return PlaneMargin(math.nan, math.nan, math.nan, False)
    distance = half - abs(cop_m)
    lo, hi = lever.anchored_bounds(theta_rad, force_z_n, 0.0, cop_m, anchor_nm)
    # the side the torque pushes the CoP towards: tau > 0 moves it to the heel (P < 0)
    if torque_nm >= 0.0:
        bound, headroom = abs(hi), hi - torque_nm
    else:
        bound, headroom = abs(lo), torque_nm - lo
    edge = config.warn_edge_fraction * half
    ahead = half - abs(cop_m + config.horizon_s * cop_rate_mps)
    warning = (distance < edge or ahead < edge
               or headroom < config.warn_headroom_fraction * bound)
    return PlaneMargin(distance, headroom, bound, warning)


#: The layout of a margin sample as a flat array (`balance/margin`): per plane, sagittal
#: then frontal, these four values.
MARGIN_FIELDS: Final[tuple[str, ...]] = ('edge_distance_m', 'headroom_nm', 'bound_nm',
                                         'warning')


#: The labels of `balance/margin`'s one dimension (comma-joined in its layout), in order.
MARGIN_LABELS: Final[tuple[str, ...]] = tuple(f'{plane}.{name}' for plane in
                                              ('sagittal', 'frontal') for name in MARGIN_FIELDS)


#: Time constant of the CoP rate's low-pass filter in the margin, s.
COP_RATE_FILTER_S: Final[float] = 0.02


def margin_values(sagittal: PlaneMargin, frontal: PlaneMargin) -> list[float]:
    """The flat array of `balance/margin`: MARGIN_FIELDS of the sagittal, then the frontal."""
    return [sagittal.edge_distance_m, sagittal.headroom_nm, sagittal.bound_nm,
            1.0 if sagittal.warning else 0.0,
            frontal.edge_distance_m, frontal.headroom_nm, frontal.bound_nm,
            1.0 if frontal.warning else 0.0]


def margin_diagnostics(margin: tuple[PlaneMargin, PlaneMargin]) -> tuple[tuple[str, float], ...]:
    """The margin as /diagnostics key-values: `margin.<plane>.<field>` (the warning 0/1)."""
    return tuple((f'margin.{label}', value) for label, value in
                 zip(MARGIN_LABELS, margin_values(*margin), strict=True))


def no_tip_step_rad(params: PlaneParams, force_z_n: float | None = None) -> float:
    """The no-tip bound of a sudden slope step of an ankle strategy, rad.

    After a step alpha the body, still upright in space, leans alpha from its posture on
    the foot. The largest lean from which an ankle torque within the no-tip bound
    (``|tau| <= F_z l``) can still hold the body's gravity moment: ``M g L sin(alpha) =
    F_z l``, i.e. ``alpha = asin(F_z l / (M g L))`` (pi / 2 when the foot could hold any
    lean). F_z defaults to the model's weight (M + m) g.
    """
    fz = params.total_weight_n if force_z_n is None else force_z_n
    ratio = fz * params.foot_half_length_m / params.gravity_moment_nm
    return math.asin(ratio) if ratio < 1.0 else math.pi / 2.0


def no_tip_push_n(params: PlaneParams, force_z_n: float | None = None) -> float:
    """The no-tip bound of a steady push on the body's CoM of an upright robot, N.

    Holding the body upright against a push F takes ``tau = F L`` at the ankle and the
    ground's horizontal reaction F at the sole, h below it: the CoP sits at
    ``F (L + h) / F_z``, inside the foot while ``F <= F_z l / (L + h)``. (Leaning into the
    push moves the CoM and raises the bound; a sudden push also has its transient.)
    """
    fz = params.total_weight_n if force_z_n is None else force_z_n
    return fz * params.foot_half_length_m / (params.com_distance_m + params.ankle_height_m)
