"""The ground's angle under one plane, observed from the ankle angle and the applied torque.

The ankle angle the encoders measure is the body's angle in space minus the ground's,
``theta = phi - alpha``, and the body in space obeys the model's pendulum (the ground enters
only through the joint's rate, which sets the drives' friction)::

    I phi'' = M g L sin(phi) + tau - b (phi' - alpha') - F_c tanh((phi' - alpha') / w_s)

with tau the torque the drives apply (the command two cycles back: the boards' latency), b
and F_c the drives' viscous and Coulomb friction. The body cannot follow a fast change of
the ground: its acceleration is bounded by the torque it is given (on the mock
``(M g L + tau_max) / I`` is about 80 rad/s², 0.08 rad/s per 1 ms cycle), so a change of the
ankle rate within one cycle that the model's acceleration does not explain is the ground's.

`GroundObserver` has two modes:

- **still** (the ground is not moving): the body's angle in space is the ankle angle plus
  the ground's angle held, ``phi = theta + alpha``, its rate the ankle rate. Each cycle the
  ankle rate is predicted from the previous cycle's with the model's acceleration; a
  measured rate further than `rate_jump_radps` from the prediction starts **moving**.
- **moving** (a slope step under way): the body is propagated by the model from its state
  before the jump, with the applied torque and the friction at the measured joint rate
  (open loop: no measurement of the body in space exists), and the ground is what the
  ankle angle leaves: ``alpha = phi - theta``. Back to still once the ground's rate (the
  body's rate in space minus the ankle rate) has stayed within `settle_radps`, or within
  `settle_fraction` of its largest value since the step began, for `settle_cycles` cycles
  in a row (the ground stopped; the fraction lets the observer leave when the model's
  errors, e.g. a friction wrong by half, have left the body's rate a few tenths of a rad/s
  off), or after `max_open_loop_s` whatever the rates.

A push accelerates the body (the ankle rate changes by its acceleration, a few hundredths
of a rad/s per cycle), a slope step steps the ankle rate, so a push does not start the
moving mode unless it is harder than the threshold allows (`push_detection_n`), and in the
still mode the observer is the ankle angle with a constant offset: normal balancing sees
the law it had. What the still mode cannot tell apart (a steady push from a slope, slow
slope changes below the threshold) it leaves to the law's CoP integral, as before.

(Why not a linear steady-state observer, e.g. a Kalman filter on (phi, phi', d, alpha,
alpha'): a Gaussian ground model that can follow a 0.1 s ramp is one that wanders by rad/s
all the time, and its steady-state gain then knows the body's angle in space only through
the slow torque balance: on the mock's recorded steps its gain moved phi and alpha together
by 5-350 times the innovation and the estimate went the wrong way; docs/constrained-law.md.)

Plain Python, no ROS, a few arithmetic operations a cycle.
"""

from __future__ import annotations

import math
from typing import Final

from biped_common.model.params import PlaneParams
from biped_common.validation import check_in_range, check_int_in_range, check_positive

#: What `ground_observer` accepts: 'off' (the constrained law on the ankle angle, as
#: before) or 'on' (its PD, damping and gravity compensation on the observed body angle in
#: space, its CoP set point shifted by the observed slope).
GROUND_OBSERVER_MODES: Final[tuple[str, str]] = ('off', 'on')

#: Coulomb friction of one plane's drives, N·m (two ankle joints x 0.03 N·m, the drives'
#: specified figure).
DEFAULT_PLANT_COULOMB_NM: Final[float] = 0.06

#: The rate scale of the Coulomb term's smoothing, tanh(w / this), rad/s.
COULOMB_SMOOTHING_RADPS: Final[float] = 0.01

#: Default threshold of the ankle rate's one-cycle surprise that starts the moving mode,
#: rad/s: a 3 rad/s ramp moves the bridge's filtered rate (50 Hz) by 0.8 rad/s in its first
#: cycle; a 16 N push on the mock's body by 0.024 rad/s.
DEFAULT_RATE_JUMP_RADPS: Final[float] = 0.2

#: Default agreement of the body's rate in space and the ankle rate that ends it, rad/s.
DEFAULT_SETTLE_RADPS: Final[float] = 0.1

#: ... or that agreement relative to the largest ground rate of the step.
DEFAULT_SETTLE_FRACTION: Final[float] = 0.25

#: Default number of cycles in a row that agreement must last.
DEFAULT_SETTLE_CYCLES: Final[int] = 20

#: Default longest open-loop propagation of the body, s.
DEFAULT_MAX_OPEN_LOOP_S: Final[float] = 0.5

#: Default time the ankle must have been slower than `rate_jump_radps` before a jump of its
#: rate is taken for the ground's, s: the end of a ramp too slow to be seen at its start
#: (the ankle then moving at the ramp's rate) is a jump of the same sign and size as the
#: start of a ramp the other way, and following it from a body state already off by the
#: whole ramp sends the law the wrong way.
DEFAULT_QUIET_S: Final[float] = 0.1

_TANH = math.tanh
_SIN = math.sin
_ISFINITE = math.isfinite


def upright_cop_m(params: PlaneParams, ground_angle_rad: float, force_z_n: float) -> float:
    """The CoP of the body at rest upright in space on a slope, from the foot's centre, m.

    At rest ``P F_z = M g L sin(phi) + h M g sin(alpha)`` (the foot's moment balance with
    the slope's load on the body, eq. 21): upright (phi = 0) ``P = h M g sin(alpha) / F_z``,
    downhill (toward the toe for alpha > 0). 0 without a positive force.
    """
    if not force_z_n > 0.0:
        return 0.0
    return (params.ankle_height_m * params.body_mass_kg * params.gravity_mps2
            * _SIN(ground_angle_rad) / force_z_n)


class GroundObserver:
    """One plane's observer of the ground's angle and the body's state in space.

    One `update` per control cycle, before the law's torque is computed. Never raises on a
    measurement: a non-finite angle, rate or torque, or a dt outside (0, max_dt_s], leaves
    the estimate as it was (the body's state then the ankle's plus the ground held) with
    the reason in `fault`. Parameters are validated at construction (ValueError).

    Args:
        params: the controller's model of the plane (M g L and I: the gravity model).
        viscous_nms_per_rad: the drives' viscous friction of the plane (both joints),
            N·m·s/rad.
        coulomb_nm: their Coulomb friction, N·m.
        rate_jump_radps: the one-cycle surprise of the ankle rate that starts the moving
            mode, rad/s.
        settle_radps: the agreement of the body's rate in space with the ankle rate that
            ends it, rad/s.
        settle_fraction: ... or that agreement as a fraction of the largest difference of
            the two since the step began, in [0, 1).
        settle_cycles: for this many cycles in a row.
        max_open_loop_s: the moving mode ends after this long in any case, s.
        quiet_s: a jump starts the moving mode only if the ankle rate stayed within
            `rate_jump_radps` for this long before it, s (0: always).
        max_dt_s: the largest dt accepted, s.

    Attributes:
        ground_angle_rad: alpha, the ground's slope under the plane (eq. 21's sign: +
            tips toward the toe edge), rad.
        body_angle_rad: phi, the body's angle in space (the plane's paper sign), rad.
        body_rate_radps: phi', rad/s.
        moving: True while a ground step is being followed (the body open loop).
        steps: how many times the moving mode was entered since the last `reset`.
        fault: None, or why the last update was refused.
    """

    def __init__(self, params: PlaneParams, viscous_nms_per_rad: float,
                 coulomb_nm: float = DEFAULT_PLANT_COULOMB_NM,
                 rate_jump_radps: float = DEFAULT_RATE_JUMP_RADPS,
                 settle_radps: float = DEFAULT_SETTLE_RADPS,
                 settle_fraction: float = DEFAULT_SETTLE_FRACTION,
                 settle_cycles: int = DEFAULT_SETTLE_CYCLES,
                 max_open_loop_s: float = DEFAULT_MAX_OPEN_LOOP_S,
                 quiet_s: float = DEFAULT_QUIET_S,
                 max_dt_s: float = 0.01) -> None:
        if not isinstance(params, PlaneParams):
            msg = f'params must be a PlaneParams, got {type(params).__name__}'
            raise ValueError(msg)
        self.params = params
        self.viscous_nms_per_rad = check_in_range('viscous_nms_per_rad', viscous_nms_per_rad,
                                                  0.0, 100.0)
        self.coulomb_nm = check_in_range('coulomb_nm', coulomb_nm, 0.0, 100.0)
        self.rate_jump_radps = check_positive('rate_jump_radps', rate_jump_radps)
        self.settle_radps = check_positive('settle_radps', settle_radps)
        self.settle_fraction = check_in_range('settle_fraction', settle_fraction, 0.0, 0.99)
        self.settle_cycles = check_int_in_range('settle_cycles', settle_cycles, 1, 100_000)
        self.max_open_loop_s = check_positive('max_open_loop_s', max_open_loop_s)
        self.quiet_s = check_in_range('quiet_s', quiet_s, 0.0, 10.0)
        self.max_dt_s = check_positive('max_dt_s', max_dt_s)
        self._mgl = params.gravity_moment_nm
        self._inv_i = 1.0 / params.body_inertia_kgm2
        self.ground_angle_rad = 0.0
        self.body_angle_rad = 0.0
        self.body_rate_radps = 0.0
        self.moving = False
        self.steps = 0
        self.fault: str | None = None
        self._prev: tuple[float, float] | None = None
        self._settled = 0
        self._open_loop_s = 0.0
        self._peak_radps = 0.0
        self._busy_s = 0.0  # the ankle's fast motion seen within the last quiet_s

    def reset(self, ground_angle_rad: float = 0.0) -> None:
        """Forget the history: still, the ground at `ground_angle_rad` (0: as calibrated)."""
        self.ground_angle_rad = ground_angle_rad if _ISFINITE(ground_angle_rad) else 0.0
        self.body_angle_rad = 0.0
        self.body_rate_radps = 0.0
        self.moving = False
        self.steps = 0
        self.fault = None
        self._prev = None
        self._settled = 0
        self._open_loop_s = 0.0
        self._peak_radps = 0.0
        self._busy_s = 0.0

    def friction_nm(self, joint_rate_radps: float) -> float:
        """The drives' friction torque at this joint rate (opposing it), N·m."""
        return (self.viscous_nms_per_rad * joint_rate_radps
                + self.coulomb_nm * _TANH(joint_rate_radps / COULOMB_SMOOTHING_RADPS))

    def acceleration_radps2(self, body_angle_rad: float, joint_rate_radps: float,
                            torque_nm: float) -> float:
        """The model's body acceleration in space: gravity, the applied torque, friction."""
        return ((self._mgl * _SIN(body_angle_rad) + torque_nm
                 - self.friction_nm(joint_rate_radps)) * self._inv_i)

    def push_detection_n(self) -> float:
        """The smallest steady push on the body's CoM that could start the moving mode, N.

        A push F changes the body's acceleration by ``F L / I``, the ankle rate by that
        times one cycle (1 ms, the bridge's filtered rate following within its lag):
        it starts the moving mode once ``F L / I x 1 ms > rate_jump_radps``.
        """
        return (self.rate_jump_radps / 1e-3 * self.params.body_inertia_kgm2
                / self.params.com_distance_m)

    def update(self, dt_s: float, theta_rad: float, omega_radps: float,
               torque_nm: float) -> bool:
        """One cycle: detect or follow a ground step; the body's state in space.

        Args:
            dt_s: time since the previous update, s (in (0, max_dt_s]).
            theta_rad: the measured ankle angle (paper sign), rad.
            omega_radps: the measured (filtered) ankle rate, rad/s.
            torque_nm: the plane torque the drives applied since the previous sample,
                N·m (the command whose effect this sample shows).

        Returns:
            True if the estimate was updated; False (held, reason in `fault`) otherwise.
        """
        try:  # the common case in one test (a sum of finite numbers is finite)
            ok = (_ISFINITE(theta_rad + omega_radps + torque_nm + dt_s)
                  and 0.0 < dt_s <= self.max_dt_s)
        except TypeError:
            ok = False
        if not ok:
            ok = self._acceptable(dt_s, theta_rad, omega_radps, torque_nm)
        if not ok:
            self.fault = (f'ground observer: refused dt_s={dt_s!r}, theta_rad={theta_rad!r}, '
                          f'omega_radps={omega_radps!r}, torque_nm={torque_nm!r}: '
                          'estimate held')
            return False
        self.fault = None
        prev = self._prev
        self._prev = (theta_rad, omega_radps)
        if prev is None:  # the first sample: nothing to predict from
            self._still(theta_rad, omega_radps)
            return True
        if not self.moving:
            theta0, omega0 = prev
            ground = self.ground_angle_rad
            phi0 = theta0 + ground
            # `acceleration_radps2(phi0, omega0, torque_nm)`, written out (every cycle)
            friction = (self.viscous_nms_per_rad * omega0
                        + self.coulomb_nm * _TANH(omega0 / COULOMB_SMOOTHING_RADPS))
            acc = (self._mgl * _SIN(phi0) + torque_nm - friction) * self._inv_i
            busy = self._busy_s  # the ankle was fast within quiet_s before this sample
            self._busy_s = (self.quiet_s if omega_radps > self.rate_jump_radps
                            or omega_radps < -self.rate_jump_radps
                            else (busy - dt_s if busy > 0.0 else 0.0))
            if busy > 0.0 or abs(omega_radps - (omega0 + dt_s * acc)) <= self.rate_jump_radps:
                self.body_angle_rad = theta_rad + ground
                self.body_rate_radps = omega_radps
                return True
            # the ground moved: the body goes on from where it was, the model's way
            self.moving = True
            self.steps += 1
            self._settled = 0
            self._open_loop_s = 0.0
            self._peak_radps = 0.0
            self.body_angle_rad = phi0
            self.body_rate_radps = omega0
        phi = self.body_angle_rad
        rate = self.body_rate_radps
        acc = self.acceleration_radps2(phi, omega_radps, torque_nm)
        phi += dt_s * (rate + 0.5 * dt_s * acc)
        rate += dt_s * acc
        self.body_angle_rad = phi
        self.body_rate_radps = rate
        self.ground_angle_rad = phi - theta_rad
        self._open_loop_s += dt_s
        ground_rate = abs(rate - omega_radps)
        if ground_rate > self._peak_radps:
            self._peak_radps = ground_rate
        settle = self.settle_fraction * self._peak_radps
        if settle < self.settle_radps:
            settle = self.settle_radps
        self._settled = self._settled + 1 if ground_rate < settle else 0
        if self._settled >= self.settle_cycles or self._open_loop_s >= self.max_open_loop_s:
            self.moving = False
        return True

    def _acceptable(self, dt_s: object, theta_rad: object, omega_radps: object,
                    torque_nm: object) -> bool:
        """The slow check of `update`'s inputs: each a finite number, dt in range."""
        try:
            return bool(_ISFINITE(theta_rad) and _ISFINITE(omega_radps)  # type: ignore[arg-type]
                        and _ISFINITE(torque_nm) and _ISFINITE(dt_s)  # type: ignore[arg-type]
                        and 0.0 < dt_s <= self.max_dt_s)  # type: ignore[operator]
        except (TypeError, OverflowError):
            return False

    def _still(self, theta_rad: float, omega_radps: float) -> None:
        self.body_angle_rad = theta_rad + self.ground_angle_rad
        self.body_rate_radps = omega_radps
