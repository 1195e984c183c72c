"""The supervisor's operator side: start, stop, reset, gain changes, the law each plane runs.

What changes the supervisor between cycles, on request: the state transitions asked for
(`start`, `stop`, `reset`, and `_enter`, the one place a state is entered), a gain change
with its bumpless switch, the law the controllers run (joint limits, anti-windup, the
identified M g L). `SupervisorControl` is a base of `BalanceSupervisor`, which sets the
state declared here in its `__init__`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

from balance_controller.control_law.constrained import (
    damped_rate_radps,
    damping_gain_nms_per_rad,
)
from balance_controller.control_law.controller import BalanceController
from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.identification import HoldEstimate, HoldIdentifier
from balance_controller.supervisor.config import PLANES, SupervisorConfig, SupervisorState
from balance_controller.supervisor.layout import (
    LEFT_PITCH,
    LEFT_ROLL,
    N_JOINTS,
    RIGHT_PITCH,
    RIGHT_ROLL,
)
from biped_common.faults import Fault
from biped_common.law_kernels import law_torque

_INIT = SupervisorState.INIT
_HOLD = SupervisorState.HOLD
_BALANCE = SupervisorState.BALANCE
_FAULT = SupervisorState.FAULT
_ESTOP = SupervisorState.ESTOP
_NAN = math.nan
_LR, _RR, _LP, _RP = LEFT_ROLL, RIGHT_ROLL, LEFT_PITCH, RIGHT_PITCH
_N_JOINTS = N_JOINTS
#: BalanceLaw fields `set_gains` accepts.
LAW_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(BalanceLaw))


class SupervisorControl:
    """The operator's requests and the laws of one supervisor (see `BalanceSupervisor`)."""

    config: SupervisorConfig
    state: SupervisorState
    fault_reason: str
    transitions: list[tuple[float, str, str]]
    laws: dict[str, BalanceLaw]
    gain_warnings: dict[str, str]
    identification: dict[str, HoldEstimate]
    identified_gravity_moment_nm: dict[str, float]
    _ident: dict[str, HoldIdentifier]
    _ctrl: dict[str, BalanceController]
    _sag: BalanceController
    _front: BalanceController
    _cop_form: dict[str, bool]
    _limits: tuple[float, ...]
    _last_now: float
    _armed: bool
    # The per-run tracking state (set by `_clear_tracking`, from `__init__` and `reset`).
    _last_stamp: float | None
    _prev_now: float | None
    _window_cycles: int
    _valid_cycles: int
    _zero_cycles: deque[int]
    _repeats: int
    _edge_run: int
    _zero_run: int
    _low_cycles: int
    _posture: tuple[float, ...]
    _hold_start: float
    #: the last (theta, omega) of the sagittal, then the frontal plane.
    _last_planes: tuple[float, float, float, float]

    def start(self) -> str | None:
        """Arm INIT -> HOLD (needed with ``auto_start=False``); None = accepted, else why not."""
        if self.state in (_FAULT, _ESTOP):
            return f'cannot start in {self.state.value}: reset() first ({self.fault_reason})'
        if self.state is not _INIT:
            return f'already started (state {self.state.value})'
        self._armed = True
        return None

    def stop(self, reason: str = 'estop requested', now_s: float | None = None) -> None:
        """Enter ESTOP from any state: latched, zero torque until `reset()`.

        Args:
            reason: why, kept in `fault_reason` and the transition.
            now_s: the time of the request, s (default: the last update's now_s).
        """
        t = self._last_now if now_s is None else now_s
        if not self.transitions:
            self.transitions.append((t, _INIT, ''))
        text = 'estop requested' if reason is None or not str(reason) else str(reason)
        if self.state is _FAULT:
            text = f'{text} (after fault: {self.fault_reason})'
        elif self.state is _ESTOP:
            return  # already latched: keep the first reason
        self._enter(t, _ESTOP, text)

    def reset(self) -> str | None:
        """Clear FAULT / ESTOP and go to INIT; None = accepted, else why refused.

        Always accepted from FAULT or ESTOP (and a no-op in INIT): INIT commands zero
        torque and moves on only once the inputs are valid again (and, with
        ``auto_start=False``, after `start()`), so a cause that persists keeps the robot in
        INIT with the reason in the command ('waiting: ...'). Refused in HOLD and BALANCE
        (a reset would drop the torque of a standing robot).
        """
        if self.state in (_HOLD, _BALANCE):
            return f'nothing to reset: state is {self.state.value} (use stop() to stop)'
        if self.state is _INIT:
            return None
        self._enter(self._last_now, _INIT, 'reset')
        self._armed = self.config.auto_start
        self._clear_tracking()
        return None

    def set_gains(self, plane: str, **gains: object) -> str | None:
        """Change the law of `plane` (any BalanceLaw field: kd, kp, kf, pd_m, dalpha_rad, ...).

        Validated first: unknown fields, non-finite or negative gains, anything BalanceLaw
        refuses, and (with ``unstable_gains='refuse'``) gains whose linearised loop is not
        Routh-Hurwitz stable are refused with the reason and change nothing. Accepted in
        BALANCE, the switch is bumpless (theta_d re-chosen so the torque is continuous,
        the integral kept).

        Returns:
            None if applied, else the reason it was refused.
        """
        if plane not in PLANES:
            return f'unknown plane {plane!r} (expected sagittal or frontal)'
        unknown = sorted(set(gains) - set(LAW_FIELDS))
        if unknown:
            return f'{plane}: unknown law field(s) {", ".join(unknown)}'
        try:
            law = dataclasses.replace(self.laws[plane], **gains)  # type: ignore[arg-type]
        except (TypeError, ValueError) as exc:
            return f'{plane}: {exc}'
        reason = self.config.value_refusal(plane, law)
        if reason is not None:
            return reason
        stability = self.config.stability_refusal(plane, law)
        if stability is not None and self.config.unstable_gains == 'refuse':
            return stability
        try:
            effective = self._effective_law(plane, law)
        except ValueError as exc:
            return f'{plane}: {exc}'
        old = self._ctrl[plane]
        ctrl = BalanceController(effective, self.config.params(plane),
                                 max_dt_s=self.config.max_dt_s)
        # A change of kind changes the integral's units (m·s <-> N·s): start it from 0.
        integral = old.integral if law.kind is old.law.kind else 0.0
        limit_z = effective.integral_limit
        if limit_z is not None:
            integral = max(-limit_z, min(limit_z, integral))
        ctrl.reset(integral)
        if self.state is _BALANCE and self.config.bumpless:
            th_s, om_s, th_f, om_f = self._last_planes
            theta, omega = (th_s, om_s) if plane == 'sagittal' else (th_f, om_f)
            self._bumpless(ctrl, theta, omega, old.last_torque_nm)
        ctrl.last_torque_nm = old.last_torque_nm
        self.laws[plane] = law
        self._ctrl[plane] = ctrl
        self._sag = self._ctrl['sagittal']
        self._front = self._ctrl['frontal']
        self._cop_form[plane] = law.kind.cop_form
        if stability is None:
            self.gain_warnings.pop(plane, None)
        else:
            self.gain_warnings[plane] = stability
        return None

    def theta_d_rad(self, plane: str) -> float:
        """The theta_d the law of `plane` runs with (the bumpless one in BALANCE), rad."""
        return self._ctrl[plane].law.theta_d_rad

    def integral(self, plane: str) -> float:
        """The integral of the law of `plane`."""
        return self._ctrl[plane].integral

    @staticmethod
    def _bumpless(ctrl: BalanceController, theta: float, omega: float, torque: float) -> None:
        """Make `ctrl` output `torque` now: through theta_d (K_p > 0), else the integral."""
        law = ctrl.law
        if law.kp > 0.0:
            ctrl.reset(ctrl.integral, ctrl.theta_d_for_torque(theta, omega, torque))
        elif law.kf > 0.0:
            base = law_torque(math.sin(theta), math.cos(theta), theta, omega, 0.0,
                              law_coefficients(law, ctrl.params))
            z = (torque - base) / law.kf
            if law.integral_limit is not None:
                z = max(-law.integral_limit, min(law.integral_limit, z))
            ctrl.reset(z)
        # K_p = K_f = 0: nothing can absorb the step (documented).

    def _identify(self) -> None:
        """The hold's estimates; with `gravity_model='identified'`, the laws' new M g L."""
        self.identification = {p: self._ident[p].estimate() for p in PLANES}
        if self.config.gravity_model != 'identified':
            return
        self.identified_gravity_moment_nm = {
            p: e.gravity_moment_nm for p, e in self.identification.items() if e.identified}
        for plane in PLANES:
            self._ctrl[plane].law = self._effective_law(plane, self.laws[plane])

    def _damped_rate(self, plane: str, ctrl: BalanceController, omega_radps: float) -> float:
        """The rate the constrained law's K_d multiplies: its added damping's dead band.

        `ctrl` runs `_effective_law`'s K_d; the part of it beyond the configured law's K_d
        acts beyond `constrained_damping_deadband_radps` only (`damped_rate_radps`).
        """
        kd = ctrl.law.kd
        if not kd > 0.0:
            return omega_radps
        return damped_rate_radps(omega_radps, 1.0 - self.laws[plane].kd / kd,
                                 self.config.constrained_damping_deadband_radps)

    def _effective_law(self, plane: str, law: BalanceLaw) -> BalanceLaw:
        """The law the controller runs: the joint limits and anti-windup applied.

        With the constrained law and a `constrained_damping_ratio`, K_d is at least the
        one that gives the ankle loop that damping ratio (the paper's law: as given).
        """
        if law.gravity_moment_nm is None and plane in self.identified_gravity_moment_nm:
            law = dataclasses.replace(
                law, gravity_moment_nm=self.identified_gravity_moment_nm[plane])
        left, right = (_LP, _RP) if plane == 'sagittal' else (_LR, _RR)
        plane_limit = 2.0 * min(self._limits[left], self._limits[right])
        if law.torque_limit_nm is not None:
            plane_limit = min(plane_limit, law.torque_limit_nm)
        integral_limit = law.integral_limit
        if integral_limit is None:
            integral_limit = self.config.integral_limit
        if integral_limit is None and law.kf > 0.0:
            # Enough to cancel the full torque, the gravity moment and the PD term over
            # twice the allowed angle range (theta_d and theta both within it), no more.
            params = self.config.params(plane)
            need = (plane_limit + params.gravity_moment_nm
                    + law.kp * 2.0 * self.config.fall_angle_limit_rad)
            integral_limit = need / law.kf
        kd = law.kd
        ratio = self.config.constrained_damping_ratio
        if self.config.control_law == 'constrained' and ratio > 0.0:
            kd = max(kd, damping_gain_nms_per_rad(self.config.params(plane), law.kp, ratio))
        return dataclasses.replace(law, kd=kd, torque_limit_nm=plane_limit,
                                   integral_limit=integral_limit)

    def _clear_tracking(self) -> None:
        self._last_stamp = None
        self._prev_now = None
        self._window_cycles = self.config.edge_zero_window_cycles
        self._valid_cycles = 0
        self._zero_cycles = deque()
        self._repeats = 0
        self._edge_run = 0
        self._zero_run = 0
        self._low_cycles = 0
        self._posture = (0.0,) * _N_JOINTS
        self._hold_start = _NAN
        self._last_planes = (0.0, 0.0, 0.0, 0.0)
        for plane, ctrl in self._ctrl.items():
            ctrl.reset(0.0, self.laws[plane].theta_d_rad)

    def _enter(self, t: float, state: SupervisorState, reason: Fault | str) -> None:
        self.state = state
        self.fault_reason = reason if state in (_FAULT, _ESTOP) else ''
        self.transitions.append((t, state, reason))
