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

    Attributes:
        deadband_nm: the dead band in N·m (``deadband_radps2 I``).
        moment_nm: d, the observed external moment on the body (the plane's sign: + tips
            it toward the toe), N·m.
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
                 max_dt_s: float = 0.01) -> None:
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
        w = self.bandwidth_radps
        inertia = params.body_inertia_kgm2
        self._k1 = 3.0 * w
        self._k2 = 3.0 * w * w
        self._k3 = inertia * w * w * w
        self._mgl = params.gravity_moment_nm
        self._inv_i = 1.0 / inertia
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next update starts the observer on its measurement."""
        self.moment_nm = 0.0
        self.baseline_nm = 0.0
        self.feedforward_nm = 0.0
        self.body_angle_rad = 0.0
        self.body_rate_radps = 0.0
        self.fault: str | None = None
        self._started = False
        self._quiet_s = self.settle_s  # no feed-forward for this long

    def update(self, dt_s: float, body_angle_rad: float, joint_rate_radps: float,
               torque_nm: float) -> float:
        """One cycle: the estimate from this sample; returns the feed-forward torque, N·m.

        Args:
            dt_s: time since the previous update, s (in (0, max_dt_s]).
            body_angle_rad: the measured body angle (paper sign), rad.
            joint_rate_radps: the measured (filtered) joint rate, rad/s (its friction).
            torque_nm: the plane torque the drives applied since the previous sample, N·m.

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
