"""The external moment on the body of one plane, observed from its angle and the applied torque.

The body in space obeys the model's pendulum with an unknown external moment d (a push on
the body, whatever the model leaves out)::

    I phi'' = M g L sin(phi) + tau - b theta' - F_c tanh(theta' / w_s) + d

with phi the body's angle in space (the ankle angle, or the ground observer's body angle),
tau the torque the drives apply (the command two cycles back: the boards' latency), theta'
the joint's rate (the drives' friction). `PushObserver` is a Luenberger observer of
(phi, phi', d), d a constant in its model, the measurement phi, its three poles at
``-bandwidth_radps`` (``k1 = 3 w``, ``k2 = 3 w^2``, ``k3 = I w^3``, forward Euler per
cycle of the measured dt).

What it gives the law is a feed-forward torque against the *sudden* part of d: the
estimate minus a washout baseline (d low-passed over `washout_s`, over `engaged_washout_s`
while the feed-forward acts), beyond a dead band (`deadband_radps2` times the plane's
inertia, continuous at its edges), times `gain`, negated. A sudden push is then met by its moment
within the observer's lag instead of waiting for the law's PD and damping to see the body
move, and as the baseline follows, the feed-forward fades and the law's CoP integral takes
the steady push over (leaning the body into it). What is slow (a slope's load the ground
observer did not see, a model error) and what is small (the joints' stiction at rest,
normal balancing) gets none: the law is the one it was.

**The load cells' measurement** (`cell_bandwidth_radps` > 0). The foot is static, so its
moment balance about the ankle ties the CoP the cells measure to the transmitted torque and
the ground's horizontal force: ``P F_z = -(tau_net + h f_x)``, ``tau_net = tau - friction``,
``f_x = M L (theta'' cos(theta) - omega^2 sin(theta)) - F_x`` with ``F_x`` the horizontal
load on the body's CoM in the ground's frame (the slope's ``M g sin(alpha)`` and a push F),
and theta'' the body's equation. A push's moment ``d = F L cos(theta)`` enters both, and
what the CoP shows of it is ``g d`` at once, with

    g = h (1 / (L cos(theta)) - M L cos(theta) / I)

(``h (1 - M L^2 / I) / L`` = 0.076 m/m upright on the mock: a 10 N push moves the CoP by
2.8 mm within the cycle, the encoders count its first 0.11 mrad about 8 ms later). The
measurement is ``y2 = P F_z + tau_net + h (M L cos(theta) (M g L sin(phi) + tau_net) / I -
M L omega^2 sin(theta) - M g sin(alpha))`` (= g d), the friction the model's at the
observer's own rate estimate (the joint's measured rate is the encoders', as late as the
angle); each cycle d moves toward ``y2 / g`` at ``cell_bandwidth_radps`` besides the
angle path's correction. The cells' noise (about 4 mN·m on the mock's sagittal moment)
is 0.05 N·m of d a sample, well inside the dead band; the friction model is the weak part
(the Coulomb term's 0.06 N·m is 1.1 N·m of d), so the cells are used only while the joint
is at rest (its measured rate within `cell_rest_radps` for `cell_quiet_s`) and its measured
rate does not lead the observer's body rate (`cell_lead_radps`): a ground turning the joint
changes its friction at once, the body's rate cannot.

While a ground step is followed (the ground observer's moving mode) the body's angle is the
model's propagation, not a measurement: `hold` re-synchronises the observer on it with no
feed-forward, for `hold_s` after the last call.

Plain Python, no ROS, a few arithmetic operations a cycle.
"""

from __future__ import annotations

import math
from typing import Final

from balance_controller.control_law.ground import (
    COULOMB_SMOOTHING_RADPS,
    DEFAULT_PLANT_COULOMB_NM,
)
from biped_common.model.params import PlaneParams
from biped_common.validation import check_in_range, check_positive

#: What `push_observer` accepts: 'off' (the constrained law as before) or 'on' (its torque
#: given the feed-forward of the observed sudden external moment).
PUSH_OBSERVER_MODES: Final[tuple[str, str]] = ('off', 'on')

#: Default bandwidth of the observer (its three poles), rad/s.
DEFAULT_BANDWIDTH_RADPS: Final[float] = 100.0

#: Default time constant of the washout baseline while the sudden moment is inside the
#: dead band, s.
DEFAULT_WASHOUT_S: Final[float] = 0.2

#: ... and while it is beyond it (the feed-forward acting), s: long beside the CoP
#: integral's take-over of a steady push (K_f 90 N·m/(m·s) on the push's CoP error of about
#: 50 mm: 4.5 N·m/s), so the body is not left between the two.
DEFAULT_ENGAGED_WASHOUT_S: Final[float] = 1.0

#: Default dead band of the feed-forward as the body's acceleration, rad/s² (times the
#: plane's inertia: N·m; 0.41 sagittal, 0.54 frontal on the mock): just above the largest
#: that normal balancing shows, the slopes' flattening starting and stopping the ground's
#: 0.11 rad/s at once (3.85 rad/s² in pilot-slope's sagittal plane, 3.63 in frontal-slope's
#: frontal one, 2.2 in the 4 N push scenario): it leaves them to the law as it was.
DEFAULT_DEADBAND_RADPS2: Final[float] = 4.2

#: Default gain of the feed-forward on the sudden moment beyond the dead band: 2 cancels a
#: moment of twice the band exactly and drives a larger one toward the polygon's bound
#: sooner (the bound keeps the foot down), which leans the body back into it. (4 reached the
#: bound sooner still and tipped the foot within 60 ms of a 12 or 16 N push, before the
#: margin's warning could lead the fall by 100 ms: docs/constrained-law.md.)
DEFAULT_GAIN: Final[float] = 2.0

#: Default bandwidth of the load cells' correction of d, rad/s (0: the angle path only):
#: the middle of the plateau of the lockstep push figure (10.5 N both signs at 100, 150,
#: 200 and 250 rad/s; 10.25 N at 300 and 400: a faster estimate follows the friction
#: model's errors at the push's start; docs/constrained-law.md).
DEFAULT_CELL_BANDWIDTH_RADPS: Final[float] = 200.0

#: The largest `cell_bandwidth_radps` accepted, rad/s (at 1 kHz a forward Euler step of
#: 0.4 of the way).
MAX_CELL_BANDWIDTH_RADPS: Final[float] = 400.0

#: Default rate of the joint beyond which the cells' measurement is not used, rad/s: the
#: friction model is the weak part of it (the Coulomb term's 0.06 N·m shows as 1.1 N·m of
#: d), and a joint at rest, or starting from rest with the body, has the friction the
#: model gives it, while a joint the ground moves under the body (a slope's flattening
#: started or stopped at once: the measured rate steps, the observer's follows in tens of
#: ms) has not.
DEFAULT_CELL_REST_RADPS: Final[float] = 0.05

#: Default time the measured joint rate must have stayed within `cell_rest_radps` before
#: the cells' measurement is used again, s.
DEFAULT_CELL_QUIET_S: Final[float] = 0.1

#: Default lead of the measured joint rate over the observer's body rate (in the joint's
#: direction) that also stops the cells' measurement, rad/s: a ground turning the joint at
#: once moves the encoders before the body could (their first count filtered is 0.03 rad/s),
#: a push's motion of the body shows in the encoders after the observer's rate, not before.
DEFAULT_CELL_LEAD_RADPS: Final[float] = 0.02

#: Default time after a reset in which the observer converges with no feed-forward, s.
DEFAULT_SETTLE_S: Final[float] = 0.05

#: Default time the feed-forward stays off after the last `hold`, s.
DEFAULT_HOLD_S: Final[float] = 0.1

_SIN = math.sin
_TANH = math.tanh
_ISFINITE = math.isfinite


def dead_zone(value: float, band: float) -> float:
    """``value`` minus its clip to [-band, band]: 0 inside the band, continuous at its edges."""
    if value > band:
        return value - band
    if value < -band:
        return value + band
    return 0.0


class PushObserver:
    """One plane's observer of the external moment on the body, and its feed-forward.

    One `update` per control cycle (or `hold` while the body's angle is not measured),
    before the law's torque is computed. Never raises on a measurement: a non-finite
    angle, rate or torque, or a dt outside (0, max_dt_s], leaves the estimate as it was and
    the feed-forward at 0, with the reason in `fault`. Parameters are validated at
    construction (ValueError).

    Args:
        params: the controller's model of the plane (M g L and I).
        viscous_nms_per_rad: the drives' viscous friction of the plane, N·m·s/rad.
        coulomb_nm: their Coulomb friction, N·m.
        bandwidth_radps: the observer's poles, rad/s (in [1, 400]: at 1 kHz the forward
            Euler step stays well inside the unit circle).
        washout_s: the baseline's time constant while the sudden moment is inside the dead
            band, s.
        engaged_washout_s: ... while it is beyond it, s (the feed-forward of a steady
            moment fades with it).
        deadband_radps2: the feed-forward acts on the sudden moment beyond this band,
            expressed as the body's acceleration (times I: `deadband_nm`), rad/s².
        gain: the feed-forward's gain on the sudden moment beyond the band, in [0, 10].
        settle_s: after a reset, the observer converges for this long with no
            feed-forward (the baseline follows the estimate), s.
        hold_s: the feed-forward stays off for this long after the last `hold`, s.
        max_dt_s: the largest dt accepted, s.
        cell_bandwidth_radps: the rate at which d follows the load cells' measurement of
            it, rad/s, in [0, MAX_CELL_BANDWIDTH_RADPS] (0: not at all, the angle path
            alone).
        cell_rest_radps: the cells' measurement is used only while the measured joint rate
            has stayed within this for `cell_quiet_s`, rad/s.
        cell_quiet_s: that time, s (0: whenever the rate is within it).
        cell_lead_radps: ... and while the measured joint rate has not led the observer's
            body rate by more than this in the joint's direction, rad/s.

    Attributes:
        deadband_nm: the dead band in N·m (``deadband_radps2 I``).
        moment_nm: d, the observed external moment on the body (the plane's sign: + tips
            it toward the toe), N·m.
        cell_moment_nm: the moment the load cells showed this cycle (`cell_moment`), N·m;
            NaN when they were not used (no CoP sample, the joint not at rest, or
            `cell_bandwidth_radps` 0).
        baseline_nm: d low-passed over `washout_s`, N·m.
        feedforward_nm: the torque to add to the law's, N·m (``-gain dead_zone(d -
            baseline, deadband_nm)``; 0 while settling, held or refused).
        body_angle_rad: the observer's phi, rad.
        body_rate_radps: its phi', rad/s.
        fault: None, or why the last update was refused.
    """

    def __init__(self, params: PlaneParams, viscous_nms_per_rad: float,
                 coulomb_nm: float = DEFAULT_PLANT_COULOMB_NM,
                 bandwidth_radps: float = DEFAULT_BANDWIDTH_RADPS,
                 washout_s: float = DEFAULT_WASHOUT_S,
                 engaged_washout_s: float = DEFAULT_ENGAGED_WASHOUT_S,
                 deadband_radps2: float = DEFAULT_DEADBAND_RADPS2,
                 gain: float = DEFAULT_GAIN,
                 settle_s: float = DEFAULT_SETTLE_S,
                 hold_s: float = DEFAULT_HOLD_S,
                 max_dt_s: float = 0.01,
                 cell_bandwidth_radps: float = DEFAULT_CELL_BANDWIDTH_RADPS,
                 cell_rest_radps: float = DEFAULT_CELL_REST_RADPS,
                 cell_quiet_s: float = DEFAULT_CELL_QUIET_S,
                 cell_lead_radps: float = DEFAULT_CELL_LEAD_RADPS) -> None:
        if not isinstance(params, PlaneParams):
            msg = f'params must be a PlaneParams, got {type(params).__name__}'
            raise ValueError(msg)
        self.params = params
        self.viscous_nms_per_rad = check_in_range('viscous_nms_per_rad', viscous_nms_per_rad,
                                                  0.0, 100.0)
        self.coulomb_nm = check_in_range('coulomb_nm', coulomb_nm, 0.0, 100.0)
        self.bandwidth_radps = check_in_range('bandwidth_radps', bandwidth_radps, 1.0, 400.0)
        self.washout_s = check_positive('washout_s', washout_s)
        self.engaged_washout_s = check_positive('engaged_washout_s', engaged_washout_s)
        self.deadband_radps2 = check_in_range('deadband_radps2', deadband_radps2, 0.0, 1000.0)
        self.deadband_nm = self.deadband_radps2 * params.body_inertia_kgm2
        self.gain = check_in_range('gain', gain, 0.0, 10.0)
        self.settle_s = check_in_range('settle_s', settle_s, 0.0, 10.0)
        self.hold_s = check_in_range('hold_s', hold_s, 0.0, 10.0)
        self.max_dt_s = check_positive('max_dt_s', max_dt_s)
        self.cell_bandwidth_radps = check_in_range('cell_bandwidth_radps', cell_bandwidth_radps,
                                                   0.0, MAX_CELL_BANDWIDTH_RADPS)
        self.cell_rest_radps = check_in_range('cell_rest_radps', cell_rest_radps, 0.0, 10.0)
        self.cell_quiet_s = check_in_range('cell_quiet_s', cell_quiet_s, 0.0, 10.0)
        self.cell_lead_radps = check_in_range('cell_lead_radps', cell_lead_radps, 0.0, 10.0)
        w = self.bandwidth_radps
        inertia = params.body_inertia_kgm2
        self._k1 = 3.0 * w
        self._k2 = 3.0 * w * w
        self._k3 = inertia * w * w * w
        self._mgl = params.gravity_moment_nm
        self._inv_i = 1.0 / inertia
        self._ml = params.body_mass_kg * params.com_distance_m
        self._mg = params.body_mass_kg * params.gravity_mps2
        self._h = params.ankle_height_m
        self._length = params.com_distance_m
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next update starts the observer on its measurement."""
        self.moment_nm = 0.0
        self.baseline_nm = 0.0
        self.feedforward_nm = 0.0
        self.body_angle_rad = 0.0
        self.body_rate_radps = 0.0
        self.fault: str | None = None
        self.cell_moment_nm = math.nan
        self._cell_busy_s = self.cell_quiet_s  # the joint's rest not yet seen
        self._started = False
        self._quiet_s = self.settle_s  # no feed-forward for this long

    def update(self, dt_s: float, body_angle_rad: float, joint_rate_radps: float,
               torque_nm: float, cop_moment_nm: float = math.nan,
               ankle_angle_rad: float = math.nan) -> float:
        """One cycle: the estimate from this sample; returns the feed-forward torque, N·m.

        Args:
            dt_s: time since the previous update, s (in (0, max_dt_s]).
            body_angle_rad: the measured body angle (paper sign), rad.
            joint_rate_radps: the measured (filtered) joint rate, rad/s (its friction).
            torque_nm: the plane torque the drives applied since the previous sample, N·m.
            cop_moment_nm: the measured CoP times the measured vertical force, ``P F_z``
                (the plane's CoP coordinate from the foot's centre), N·m; NaN (default):
                no cell measurement this cycle (the angle path alone).
            ankle_angle_rad: the measured ankle angle theta (the body's angle to the
                sole), rad; its difference to `body_angle_rad` is the slope. NaN: the
                body angle (flat ground).

        Returns:
            `feedforward_nm` (0.0 on a refused update, reason in `fault`).
        """
        _float = float
        if (type(dt_s) is _float and type(body_angle_rad) is _float  # the cycle's case
                and type(joint_rate_radps) is _float and type(torque_nm) is _float):
            ok = (_ISFINITE(dt_s + body_angle_rad + joint_rate_radps + torque_nm)
                  and 0.0 < dt_s <= self.max_dt_s)
        else:
            ok = self._acceptable(dt_s, body_angle_rad, joint_rate_radps, torque_nm)
        if not ok:
            self.fault = (f'push observer: refused dt_s={dt_s!r}, '
                          f'body_angle_rad={body_angle_rad!r}, '
                          f'joint_rate_radps={joint_rate_radps!r}, torque_nm={torque_nm!r}: '
                          'estimate held, no feed-forward')
            self.feedforward_nm = 0.0
            return 0.0
        self.fault = None
        if not self._started:
            self._started = True
            self.body_angle_rad = body_angle_rad
            self.body_rate_radps = joint_rate_radps
            self.feedforward_nm = 0.0
            return 0.0
        phi = self.body_angle_rad
        rate = self.body_rate_radps
        d = self.moment_nm
        # the ground observer's friction model (`GroundObserver.friction_nm`), written out
        friction = (self.viscous_nms_per_rad * joint_rate_radps
                    + self.coulomb_nm * _TANH(joint_rate_radps / COULOMB_SMOOTHING_RADPS))
        acc = (self._mgl * _SIN(phi) + torque_nm - friction + d) * self._inv_i
        phi += dt_s * (rate + 0.5 * dt_s * acc)
        rate += dt_s * acc
        e = body_angle_rad - phi
        self.body_angle_rad = phi + dt_s * self._k1 * e
        self.body_rate_radps = rate + dt_s * self._k2 * e
        d += dt_s * self._k3 * e
        wc = self.cell_bandwidth_radps
        if wc:
            rest = self.cell_rest_radps
            # the joint ahead of the body in its direction (0 while the encoders see no motion)
            lead = joint_rate_radps - self.body_rate_radps
            if joint_rate_radps < 0.0:
                lead = -lead
            elif joint_rate_radps == 0.0:
                lead = 0.0
            busy = self._cell_busy_s
            busy = (self.cell_quiet_s if joint_rate_radps > rest or joint_rate_radps < -rest
                    or lead > self.cell_lead_radps else busy - dt_s)
            self._cell_busy_s = busy
            cells = (self.cell_moment(body_angle_rad, self.body_rate_radps, torque_nm,
                                      cop_moment_nm, ankle_angle_rad)
                     if busy <= 0.0 and _ISFINITE(cop_moment_nm) else math.nan)
            if cells == cells:  # not NaN: the cells tell d this cycle
                gain = dt_s * wc
                d += (gain if gain < 1.0 else 1.0) * (cells - d)
            else:
                self.cell_moment_nm = math.nan  # not used this cycle
        self.moment_nm = d
        quiet = self._quiet_s
        if quiet > 0.0:  # settling or held: the baseline is the estimate
            self._quiet_s = quiet - dt_s
            self.baseline_nm = d
            self.feedforward_nm = 0.0
            return 0.0
        base = self.baseline_nm
        tau_w = (self.washout_s if -self.deadband_nm <= d - base <= self.deadband_nm
                 else self.engaged_washout_s)
        base += dt_s / tau_w * (d - base)
        self.baseline_nm = base
        ff = -self.gain * dead_zone(d - base, self.deadband_nm)
        self.feedforward_nm = ff
        return ff

    def cell_moment(self, body_angle_rad: float, rate_radps: float, torque_nm: float,
                    cop_moment_nm: float, ankle_angle_rad: float = math.nan) -> float:
        """The external moment on the body the load cells show, ``y2 / g``, N·m.

        See the module docstring: the foot's moment balance with the body's equation, the
        transmitted torque ``torque_nm`` minus the friction at `rate_radps` (taken for the
        joint's rate: the ground still). Also kept in `cell_moment_nm`. With the body so far
        over that ``g`` is not positive (``cos(theta) <= 0``) the cells tell nothing of d:
        NaN (`update` then leaves its estimate to the angle).
        """
        theta = body_angle_rad if not _ISFINITE(ankle_angle_rad) else ankle_angle_rad
        c = math.cos(theta)
        s = _SIN(theta)
        ml = self._ml
        g = self._h * (1.0 / (self._length * c) - ml * c * self._inv_i) if c > 0.0 else 0.0
        if not g > 0.0:
            self.cell_moment_nm = math.nan
            return math.nan
        net = torque_nm - (self.viscous_nms_per_rad * rate_radps
                           + self.coulomb_nm * _TANH(rate_radps / COULOMB_SMOOTHING_RADPS))
        slope = body_angle_rad - theta
        y2 = cop_moment_nm + net + self._h * (
            ml * c * (self._mgl * _SIN(body_angle_rad) + net) * self._inv_i
            - ml * rate_radps * rate_radps * s - self._mg * _SIN(slope))
        moment = y2 / g
        self.cell_moment_nm = moment
        return moment

    def hold(self, body_angle_rad: float, body_rate_radps: float) -> None:
        """The body's state comes from elsewhere this cycle: follow it, no feed-forward.

        The observer's state is set to (`body_angle_rad`, `body_rate_radps`), the
        estimate and the baseline kept, and the feed-forward is 0 for `hold_s` from now.
        Non-finite values are ignored (the state kept).
        """
        if _ISFINITE(body_angle_rad) and _ISFINITE(body_rate_radps):
            self.body_angle_rad = body_angle_rad
            self.body_rate_radps = body_rate_radps
            self._started = True
        self.baseline_nm = self.moment_nm
        self.feedforward_nm = 0.0
        self._quiet_s = max(self._quiet_s, self.hold_s)
        self._cell_busy_s = self.cell_quiet_s  # the joint's rest to be seen again

    def _acceptable(self, dt_s: object, body_angle_rad: object, joint_rate_radps: object,
                    torque_nm: object) -> bool:
        """Each input a finite number (not a bool), dt in (0, max_dt_s]."""
        for value in (dt_s, body_angle_rad, joint_rate_radps, torque_nm):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return False
            try:
                if not _ISFINITE(value):
                    return False
            except OverflowError:
                return False
        return 0.0 < dt_s <= self.max_dt_s  # type: ignore[operator]
