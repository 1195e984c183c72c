"""Discrete-time balance controller core for the live loop: one call per cycle, measured dt."""

from __future__ import annotations

import dataclasses
import math

from balance_controller.control_law.laws import BalanceLaw, LawKind, law_coefficients
from biped_common.law_kernels import law_torque
from biped_common.model.params import PlaneParams

#: Below this total normal force (N) the measured CoP is not trusted (integral held).
DEFAULT_MIN_TOTAL_FORCE_N = 1.0

_ISFINITE = math.isfinite
_SIN = math.sin
_COS = math.cos
_GC_COP = LawKind.GC_COP


class BalanceController:
    """The balance law sampled once per control cycle.

    Each `update` integrates the error measured at this sample over the measured cycle
    time (forward Euler: ``z += e * dt``) and returns the law's torque with the new
    integral. The integral never assumes a nominal period.

    `update` runs inside the 1 kHz cycle and never raises on a measurement: a non-finite
    or missing measurement gives zero torque with the integral held and the reason in
    `fault`; a dt outside (0, max_dt_s] does not advance the integral (reason in
    `dt_fault`); a CoP outside the support polygon is clipped to it (`cop_clipped`). The
    caller (the state machine) decides whether to latch FAULT. Parameters set at
    construction are validated and raise ValueError.

    Args:
        law: the balance law (gains, kind, setpoints, options).
        params: model parameters (M g L of the compensation, l for the CoP, K_w).
        min_total_force_n: the integral is held while F_H + F_T is below this (the CoP is
            meaningless without load).
        max_dt_s: a cycle longer than this does not advance the integral (flagged in
            `dt_fault`): the integral must not jump after a stall.
        cop_limits_m: (rear, front) edges of the support polygon along the sole from its
            centre, m; the CoP is clipped to them (default (-l, +l), the foot's edges).

    Attributes:
        fault: None, or why the last `update` gave zero torque (a non-finite or missing
            measurement); cleared by the next good update.
        dt_fault: None, or why the last `update` did not advance the integral (dt out of
            range).
        cop_clipped: the last CoP (measured or computed) lay outside `cop_limits_m` and was
            clipped.
        fault_count: number of updates that gave zero torque for a fault.
    """

    def __init__(self, law: BalanceLaw, params: PlaneParams | None = None, *,
                 min_total_force_n: float = DEFAULT_MIN_TOTAL_FORCE_N,
                 max_dt_s: float = 0.1,
                 cop_limits_m: tuple[float, float] | None = None) -> None:
        if not isinstance(law, BalanceLaw):
            msg = f'law must be a BalanceLaw, got {type(law).__name__}'
            raise ValueError(msg)
        params = PlaneParams() if params is None else params
        if not isinstance(params, PlaneParams):
            msg = f'params must be a PlaneParams, got {type(params).__name__}'
            raise ValueError(msg)
        if not (math.isfinite(min_total_force_n) and min_total_force_n >= 0.0):
            msg = f'min_total_force_n must be finite and >= 0, got {min_total_force_n}'
            raise ValueError(msg)
        if not (math.isfinite(max_dt_s) and max_dt_s > 0.0):
            msg = f'max_dt_s must be finite and > 0, got {max_dt_s}'
            raise ValueError(msg)
        self.law = law
        self.params = params
        self.min_total_force_n = float(min_total_force_n)
        self.max_dt_s = float(max_dt_s)
        self._half = params.foot_half_length_m
        if cop_limits_m is None:
            cop_limits_m = (-self._half, self._half)
        try:
            rear, front = (float(v) for v in cop_limits_m)
        except (TypeError, ValueError):
            msg = f'cop_limits_m must be two numbers (rear, front), got {cop_limits_m!r}'
            raise ValueError(msg) from None
        if not (math.isfinite(rear) and math.isfinite(front) and rear < front):
            msg = f'cop_limits_m must be finite with rear < front, got {cop_limits_m!r}'
            raise ValueError(msg)
        self.cop_limits_m = (rear, front)
        self.fault_count = 0
        self.reset()

    def reset(self, integral: float = 0.0, theta_d_rad: float | None = None) -> None:
        """Clear (or set) the integral and optionally change theta_d (e.g. bumpless start).

        Raises:
            ValueError: non-finite values.
        """
        if not math.isfinite(integral):
            msg = f'integral must be finite, got {integral}'
            raise ValueError(msg)
        if theta_d_rad is not None:
            if not math.isfinite(theta_d_rad):
                msg = f'theta_d_rad must be finite, got {theta_d_rad}'
                raise ValueError(msg)
            self.law = dataclasses.replace(self.law, theta_d_rad=float(theta_d_rad))
        self._coeffs = law_coefficients(self.law, self.params)
        self.integral = float(integral)
        self.last_torque_nm = 0.0
        self.last_error = 0.0
        self.saturated = False
        self.bound_active = False
        self.fault: str | None = None
        self.dt_fault: str | None = None
        self.cop_clipped = False

    def torque_nm(self, theta_rad: float, dtheta_radps: float) -> float:
        """The law's torque for the current integral, without integrating (N·m)."""
        tau = law_torque(math.sin(theta_rad), math.cos(theta_rad), theta_rad, dtheta_radps,
                         self.integral, self._coeffs)
        limit = self.law.torque_limit_nm
        if limit is not None:
            tau = max(-limit, min(limit, tau))
        return tau

    def theta_d_for_torque(self, theta_rad: float, dtheta_radps: float,
                           torque_nm: float) -> float:
        """The theta_d that makes the law output torque_nm now (bumpless switch-over).

        Raises:
            ValueError: Kp is 0 (theta_d has no effect) or input non-finite.
        """
        for name, v in (('theta_rad', theta_rad), ('dtheta_radps', dtheta_radps),
                        ('torque_nm', torque_nm)):
            if not math.isfinite(v):
                msg = f'{name} must be finite, got {v}'
                raise ValueError(msg)
        if self.law.kp == 0.0:
            msg = 'theta_d cannot set the torque when kp == 0'
            raise ValueError(msg)
        _b0, kd, kp, kf, gs, gc = self._coeffs
        rest = (-kd * dtheta_radps - kp * theta_rad + kf * self.integral
                - gs * math.sin(theta_rad) + gc * math.cos(theta_rad))
        return (torque_nm - rest) / kp

    def _measurement_fault(self, theta_rad: float, dtheta_radps: float,
                           heel_n: float | None, toe_n: float | None,
                           cop_m: float | None) -> str | None:
        """Why this cycle's measurements cannot be used (None if they can)."""
        values = {'theta_rad': theta_rad, 'dtheta_radps': dtheta_radps, 'heel_n': heel_n,
                  'toe_n': toe_n, 'cop_m': cop_m}
        for name, value in values.items():
            if value is None:
                continue
            try:
                finite = math.isfinite(value)
            except TypeError:
                return f'measurement {name} is not a number: {value!r}'
            except OverflowError:  # an int too large for a float (its repr may be too long)
                return f'measurement {name} is an int too large for a float'
            if not finite:
                return f'non-finite measurement {name}={value!r}'
        if (heel_n is None) != (toe_n is None):
            return f'heel_n and toe_n must both be given, got {heel_n}, {toe_n}'
        if self.law.kind.cop_form:
            if cop_m is None and heel_n is None:
                return 'the CoP law (20) needs cop_m or heel_n and toe_n'
        elif heel_n is None:
            return 'the force-form laws (1), (2), (19), (22) need heel_n and toe_n'
        return None

    def update(self, dt_s: float, theta_rad: float, dtheta_radps: float,
               heel_n: float | None = None, toe_n: float | None = None,
               cop_m: float | None = None,
               bounds: tuple[float, float] | None = None) -> float:
        """One control cycle: integrate the measured error over dt_s, return the torque.

        Never raises: see the class docstring for what a bad measurement or dt does.

        Args:
            dt_s: measured time since the previous sample, s (> 0, <= max_dt_s; otherwise
                the integral is not advanced this cycle and `dt_fault` says why).
            theta_rad: measured ankle angle (paper sign).
            dtheta_radps: measured (filtered) ankle rate.
            heel_n: F_H, N (force forms need heel and toe).
            toe_n: F_T, N.
            cop_m: measured CoP along the sole from its centre, m (CoP form; if None it is
                computed from heel_n and toe_n by eq. 16). Clipped to `cop_limits_m`.
            bounds: (lo, hi), N·m: this cycle's torque bounds on top of the symmetric
                limit (the constrained law's polygon bounds); None: the limit alone (the
                paper's law, unchanged). While the torque is held by a bound the integral
                is back-calculated (tracks) so that the law's unbounded torque equals the
                bounded one: it absorbs the excess of the rest of the law, does not wind
                up, and the torque leaves the bound continuously; `bound_active` tells
                (True on a cycle the bound clipped the law).

        Returns:
            tau, N·m (after saturation if a limit is set); 0.0 on a fault (`fault` set).
        """
        try:  # the common case, the CoP law given finite numbers, in one test
            usable = (heel_n is None and toe_n is None and cop_m is not None
                      and self.law.kind is _GC_COP and _ISFINITE(theta_rad)
                      and _ISFINITE(dtheta_radps) and _ISFINITE(cop_m))
        except (TypeError, OverflowError):  # a non-number, an int too large: named below
            usable = False
        reason = (None if usable else
                  self._measurement_fault(theta_rad, dtheta_radps, heel_n, toe_n, cop_m))
        self.cop_clipped = False
        if reason is not None:
            self.fault = reason
            self.fault_count += 1
            self.saturated = False
            self.last_error = 0.0
            self.last_torque_nm = 0.0
            return 0.0
        self.fault = None
        huge = False
        try:
            dt_ok = math.isfinite(dt_s) and 0.0 < dt_s <= self.max_dt_s
        except TypeError:
            dt_ok = False
        except OverflowError:  # an int too large for a float (too long to print, maybe)
            dt_ok, huge = False, True
        if dt_ok:
            self.dt_fault = None
            step_s = float(dt_s)
        else:
            shown = 'an int too large for a float' if huge else dt_s
            self.dt_fault = (f'dt_s must be in (0, {self.max_dt_s}] s, got {shown}: '
                             'integral not advanced')
            step_s = 0.0
        law = self.law
        total = None if heel_n is None else heel_n + toe_n  # type: ignore[operator]
        if law.kind is _GC_COP:  # law.kind.cop_form
            if cop_m is None:
                cop_m = (self._half * (toe_n - heel_n) / total  # type: ignore[operator]
                         if total >= self.min_total_force_n else None)  # type: ignore[operator]
            trusted = cop_m is not None and (total is None or total >= self.min_total_force_n)
            if trusted and cop_m is not None:  # (trusted implies a CoP: for the checker)
                rear, front = self.cop_limits_m
                # min(front, max(rear, cop_m)) without the two calls: the same value.
                clipped = cop_m if cop_m > rear else rear
                if not clipped < front:
                    clipped = front
                self.cop_clipped = clipped != cop_m
                cop_m = clipped
            error = law.pd_m - cop_m if trusted else 0.0  # type: ignore[operator]
        else:
            trusted = total >= self.min_total_force_n  # type: ignore[operator]
            error = heel_n - toe_n - law.fd_n if trusted else 0.0  # type: ignore[operator]
        candidate = self.integral + error * step_s
        limit_z = law.integral_limit
        if limit_z is not None:  # max(-limit_z, min(limit_z, candidate))
            if not candidate < limit_z:
                candidate = limit_z
            if not candidate > -limit_z:
                candidate = -limit_z
        s = _SIN(theta_rad)
        c = _COS(theta_rad)
        raw = law_torque(s, c, theta_rad, dtheta_radps, candidate, self._coeffs)
        tau = raw
        limit = law.torque_limit_nm
        self.saturated = False
        if bounds is not None:
            return self._bounded(bounds, step_s, error, candidate, raw, s, c, theta_rad,
                                 dtheta_radps)
        if limit is not None and abs(raw) > limit:
            tau = math.copysign(limit, raw)
            self.saturated = True
            if step_s > 0.0 and law.kf * error * (raw - tau) > 0.0:
                # Conditional integration: integrate only up to where the torque reaches
                # the limit (the torque is affine in the integral with slope kf), never
                # further into the saturation.
                old = law_torque(s, c, theta_rad, dtheta_radps, self.integral, self._coeffs)
                if abs(old) < limit:
                    candidate = self.integral + (tau - old) / law.kf
                else:
                    candidate = self.integral
                raw = law_torque(s, c, theta_rad, dtheta_radps, candidate, self._coeffs)
                tau = max(-limit, min(limit, raw))
        self.integral = candidate
        self.last_error = error
        self.last_torque_nm = tau
        return tau

    def _bounded(self, bounds: tuple[float, float], step_s: float, error: float,
                 candidate: float, raw: float, s: float, c: float, theta_rad: float,
                 dtheta_radps: float) -> float:
        """The end of `update` with torque bounds (lo, hi) on top of the limit."""
        lo, hi = bounds
        limit = self.law.torque_limit_nm
        if limit is not None:
            lo = max(lo, -limit)
            hi = min(hi, limit)
        if not lo <= hi:  # empty (a bound beyond the opposite limit): the nearer limit
            lo = hi = max(-limit, min(limit, 0.5 * (lo + hi))) if limit is not None else 0.0
        tau = raw
        active = False
        if not lo <= raw <= hi:
            tau = hi if raw > hi else lo
            active = True
            kf = self.law.kf
            if step_s > 0.0 and kf > 0.0:
                # Back-calculation (tracking): the integral absorbs the excess of the rest
                # of the law, so the law's unbounded torque equals the bounded one. The
                # torque is affine in the integral with slope kf.
                candidate += (tau - raw) / kf
                limit_z = self.law.integral_limit
                if limit_z is not None:
                    candidate = max(-limit_z, min(limit_z, candidate))
                raw = law_torque(s, c, theta_rad, dtheta_radps, candidate, self._coeffs)
                tau = max(lo, min(hi, raw))
        self.saturated = active
        self.bound_active = active
        self.integral = candidate
        self.last_error = error
        self.last_torque_nm = tau
        return tau
