"""The balance supervisor: law (20) in both planes, hip PD, the state machine, one call a cycle."""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Sequence

from balance_controller.control_law.constrained import (
    COP_RATE_FILTER_S,
    CopLever,
    PlaneMargin,
    plane_margin,
)
from balance_controller.control_law.controller import BalanceController
from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.fast_init import positional_maker
from balance_controller.identification import HoldEstimate, HoldIdentifier
from balance_controller.supervisor.config import (
    PLANES,
    SupervisorCommand,
    SupervisorConfig,
    SupervisorInputs,
    SupervisorState,
)
from biped_common.faults import Fault, FaultKind, FaultSource
from biped_common.joints import CELL_NAMES, JOINT_NAMES, PLANE_SIGN
from biped_common.law_kernels import law_torque

_INIT = SupervisorState.INIT
_HOLD = SupervisorState.HOLD
_BALANCE = SupervisorState.BALANCE
_FAULT = SupervisorState.FAULT
_ESTOP = SupervisorState.ESTOP
_NAN = math.nan
_K = FaultKind
_ISFINITE = math.isfinite
_COS = math.cos
_N_JOINTS = len(JOINT_NAMES)
_N_CELLS = len(CELL_NAMES)
_ZERO_EFFORT = (0.0,) * _N_JOINTS
# Canonical joint indices (JOINT_NAMES order).
_LR, _RR, _LP, _RP, _SW, _SY = (JOINT_NAMES.index(n) for n in (
    'left_ankle_roll', 'right_ankle_roll', 'left_ankle_pitch', 'right_ankle_pitch',
    'leg_swing', 'lateral_sway'))
_ANKLES = (_LR, _RR, _LP, _RP)
# Paper theta and tau of a plane from its ankles (model.joints: plane_angle_rad, joint_torques_nm).
_SIGN_S = PLANE_SIGN['sagittal']
_SIGN_F = PLANE_SIGN['frontal']
#: The support edges: (name, cell indices). Sagittal heel/toe = all rear/front cells;
#: frontal: the left edge is the left foot's left cells, the right edge the right foot's
#: right cells (the outer edges of the double support, the paper's F_T/F_H of that plane).
SUPPORT_EDGES: tuple[tuple[str, tuple[int, ...]], ...] = tuple(
    (label, tuple(i for i, c in enumerate(CELL_NAMES) if pick(c))) for label, pick in (
        ('heel', lambda c: '_rear_' in c),
        ('toe', lambda c: '_front_' in c),
        ('left edge', lambda c: c.startswith('left_') and c.endswith('_left')),
        ('right edge', lambda c: c.startswith('right_') and c.endswith('_right')),
    ))
# The same cells as plain indices, for the per-cycle sums (heel, toe: 4 cells; the side
# edges: 2).
(_H0, _H1, _H2, _H3), (_T0, _T1, _T2, _T3), (_L0, _L1), (_R0, _R1) = (
    cells for _, cells in SUPPORT_EDGES)
#: BalanceLaw fields `set_gains` accepts.
LAW_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(BalanceLaw))
#: The margin of a cycle without a command (INIT, FAULT, ESTOP): unknown, no warning.
NO_MARGIN: PlaneMargin = PlaneMargin(_NAN, _NAN, _NAN, False)
_ZERO_HISTORY: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
#: SupervisorCommand(*fields) without the frozen __init__'s per-field cost (every cycle).
_make_command = positional_maker(SupervisorCommand)



def _fault(kind: FaultKind, detail: str) -> Fault:
    """A fault the supervisor found (a FAULT reason, or a reason INIT waits for)."""
    return Fault(kind, detail, source=FaultSource.SUPERVISOR)

class BalanceSupervisor:
    """The balance core of the loop: state machine, law (20) in both planes, hip PD, checks.

    One `update` per control cycle with the time passed in; plain data in and out; no
    clock, no threads; `update` never raises. See docs/supervisor.md for the states, the
    faults and their bounds in cycles, the bumpless switch and the gain validation.

    Args:
        config: the validated configuration (gains checked there).
        joint_names: the joint order of the commands: a permutation of JOINT_NAMES.

    Raises:
        ValueError: a bad `config` type or `joint_names`.

    Attributes:
        state: the current SupervisorState.
        fault_reason: '' or why FAULT / ESTOP ('kind: detail').
        transitions: (t, state, reason) of every state entered (the first is INIT at the
            first update).
        laws: the accepted law of each plane (as set; theta_d is the bumpless one in
            `theta_d_rad`).
        gain_warnings: plane -> why its gains were accepted although their linearised loop
            is unstable (only with `unstable_gains='warn'`).
        identification: plane -> the M g L estimate of the last hold (empty before the
            first HOLD -> BALANCE, and always without `hold_excitation_rad` and with
            `gravity_model='model'`: the paper's hold identifies nothing, see
            `balance_controller.identification`).
        identified_gravity_moment_nm: plane -> the identified M g L the compensation uses
            (`gravity_model='identified'` and identified within the bound; else absent).
        margin: (sagittal, frontal) `PlaneMargin` of the last update: the CoP's distance to
            the support edge, the torque's headroom to the no-tip bound, the tip warning
            (NO_MARGIN in both without a command). Computed when read (the cycle keeps
            only its inputs), so a reader that publishes it every N cycles pays for it
            every N cycles.
        margin_warning: (sagittal, frontal) tip warning of the last update, computed every
            cycle (the same value as `margin`'s warnings, at the same cycle).
        bound_active: (sagittal, frontal): the constrained law's polygon bound held the
            torque in the last update (always False with the paper's law).
    """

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

    def __init__(self, config: SupervisorConfig,
                 joint_names: Sequence[str] = JOINT_NAMES) -> None:
        if not isinstance(config, SupervisorConfig):
            msg = f'config must be a SupervisorConfig, got {type(config).__name__}'
            raise ValueError(msg)
        names = tuple(joint_names)
        if sorted(names) != sorted(JOINT_NAMES):
            msg = f'joint_names must be a permutation of {JOINT_NAMES}, got {names}'
            raise ValueError(msg)
        self.config = config
        self.joint_names = names
        #: canonical index of each output joint, None when the order is JOINT_NAMES.
        self._out_idx = (None if names == JOINT_NAMES
                         else tuple(JOINT_NAMES.index(n) for n in names))
        self._limits = config.torque_limit_nm
        self.laws: dict[str, BalanceLaw] = {'sagittal': config.sagittal_law,
                                            'frontal': config.frontal_law}
        self.gain_warnings: dict[str, str] = {}
        self.identification: dict[str, HoldEstimate] = {}
        self.identified_gravity_moment_nm: dict[str, float] = {}
        self._ident = {p: HoldIdentifier(max_relative_ci=config.identification_max_relative_ci)
                       for p in PLANES}
        #: the hold is identified only when asked (an excitation, or the identified model)
        self._identifying = (config.hold_excitation_rad > 0.0
                             or config.gravity_model == 'identified')
        if self._identifying:  # numpy's first solve costs ~50 ms: not in the cycle
            HoldIdentifier.warm_up()
        if config.unstable_gains == 'warn':
            for plane in PLANES:
                reason = config.stability_refusal(plane, self.laws[plane])
                if reason is not None:
                    self.gain_warnings[plane] = reason
        self._ctrl: dict[str, BalanceController] = {
            plane: BalanceController(self._effective_law(plane, self.laws[plane]),
                                     config.params(plane), max_dt_s=config.max_dt_s)
            for plane in PLANES}
        self._sag = self._ctrl['sagittal']
        self._front = self._ctrl['frontal']
        self._cop_form = {p: self.laws[p].kind.cop_form for p in PLANES}
        self._constrained = config.control_law == 'constrained'
        self._cop_margin_m = config.cop_margin_m
        self._lever_s = CopLever.of(config.params('sagittal'))
        self._lever_f = CopLever.of(config.params('frontal'))
        self._margin_cfg = cfg_m = config.margin_config()
        # The warning's constants per plane (the same expressions as `plane_margin`'s, so
        # the per-cycle warning is that function's to the bit): half length, the edge
        # distance that warns, h M L / I.
        self._warn_s = (self._lever_s.half_length_m,
                        cfg_m.warn_edge_fraction * self._lever_s.half_length_m,
                        self._lever_s.h_ml_over_i)
        self._warn_f = (self._lever_f.half_length_m,
                        cfg_m.warn_edge_fraction * self._lever_f.half_length_m,
                        self._lever_f.h_ml_over_i)
        self._warn_common = (cfg_m.horizon_s, cfg_m.warn_headroom_fraction)
        #: the inputs of this cycle's full margin (computed when `margin` is read), or None
        #: without a command; the computed margin, or None until read.
        self._margin_inputs: tuple[float, ...] | None = None
        self._margin_value: tuple[PlaneMargin, PlaneMargin] | None = None
        self.margin_warning: tuple[bool, bool] = (False, False)
        #: per plane (sagittal, frontal): the plane torques of the last two commands, oldest
        #: first (what the measured CoP shows: `_anchor`).
        self._torque_history: tuple[tuple[float, float], tuple[float, float]] = _ZERO_HISTORY
        self._cop_prev: tuple[float, float] | None = None
        self._cop_rate = (0.0, 0.0)
        period = config.control_period_s
        self._inv_period = 1.0 / period
        self._rate_gain = period / (COP_RATE_FILTER_S + period)
        self.bound_active: tuple[bool, bool] = (False, False)
        self.transitions: list[tuple[float, str, str]] = []
        self.state = _INIT
        self.fault_reason = ''
        self._last_now = _NAN
        self._armed = config.auto_start
        self._in_names: object = None
        self._in_idx: tuple[int, ...] | None = None
        self._in_error: Fault | None = None
        self._clear_tracking()

    # -- public control ------------------------------------------------------------------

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

    # -- the cycle -----------------------------------------------------------------------

    def update(self, now_s: float, inputs: SupervisorInputs) -> SupervisorCommand:
        """One control cycle: check the inputs, step the state machine, compute the torques.

        Never raises: any bad input is a FAULT (in HOLD / BALANCE) or a reason to wait (in
        INIT), and an unexpected error is a FAULT 'internal: ...'.

        Args:
            now_s: the time of this cycle, s (the clock the input age is measured on).
            inputs: this cycle's measurements.

        Returns:
            The command (zero and disabled unless HOLD or BALANCE).
        """
        try:
            return self._update(now_s, inputs)
        except Exception as exc:  # the cycle must never raise
            stamp = getattr(inputs, 'stamp_s', _NAN)
            return self._problem(now_s, stamp, _fault(_K.INTERNAL, f'{type(exc).__name__}: {exc}'))

    def _update(self, now_s: float, inputs: SupervisorInputs) -> SupervisorCommand:
        if not self.transitions:
            self.transitions.append((now_s, _INIT, ''))
        self._last_now = now_s
        state = self.state
        if state is _FAULT or state is _ESTOP:
            stamp = getattr(inputs, 'stamp_s', _NAN)
            return self._zero(stamp, self.fault_reason)
        if type(inputs) is not SupervisorInputs:
            return self._problem(now_s, _NAN, _fault(
                _K.BAD_INPUT, f'inputs must be SupervisorInputs, got {type(inputs).__name__}'))
        stamp = inputs.stamp_s
        names = inputs.joint_names
        if names is not self._in_names and names != self._in_names:
            self._map_names(names)
        if self._in_error is not None:
            return self._problem(now_s, stamp, self._in_error)
        q: Sequence[float] = inputs.position_rad
        w: Sequence[float] = inputs.velocity_radps
        cells = inputs.cell_forces_n
        if len(q) != _N_JOINTS or len(w) != _N_JOINTS or len(cells) != _N_CELLS:
            return self._problem(now_s, stamp, _fault(_K.BAD_INPUT,
                f'expected {_N_JOINTS} positions, {_N_JOINTS} velocities and '
                f'{_N_CELLS} cell forces, got {len(q)}, {len(w)}, {len(cells)}'))
        idx = self._in_idx
        if idx is not None:
            q = [q[i] for i in idx]
            w = [w[i] for i in idx]
        try:
            finite = _ISFINITE(now_s + stamp + sum(q) + sum(w) + sum(cells))
        except TypeError:
            finite = False
        if not finite:
            return self._problem(now_s, stamp, self._non_finite(now_s, inputs))
        upstream = inputs.upstream_faults
        if type(inputs.sensors_valid) is not bool or not isinstance(upstream, (tuple, list)):
            return self._problem(now_s, stamp, _fault(_K.BAD_INPUT,
                'sensors_valid must be a bool and upstream_faults a tuple of '
                f'str, got {inputs.sensors_valid!r}, {upstream!r}'))
        if not inputs.sensors_valid or upstream:
            faults = '; '.join(str(f) for f in upstream) or 'sensors_valid is False'
            return self._problem(now_s, stamp, _fault(_K.UPSTREAM, faults))
        cfg = self.config
        # Freshness and the measured dt.
        last = self._last_stamp
        age = now_s - stamp
        if age < -cfg.max_input_age_s:
            return self._problem(now_s, stamp, _fault(_K.STALE,
                f'input stamp {stamp:.6f} s is {-age * 1e3:.3g} ms ahead of now '
                f'(max_input_age_s {cfg.max_input_age_s:g})'))
        if age > cfg.max_input_age_s:
            return self._problem(now_s, stamp, _fault(_K.STALE,
                f'input stamp {stamp:.6f} s is {age * 1e3:.3g} ms older than now '
                f'(max_input_age_s {cfg.max_input_age_s:g})'))
        # The clock: it must not run backwards nor jump (a jump would skip HOLD or age the
        # integral); `_last_now` is the previous update's now_s.
        prev_now = self._prev_now
        self._prev_now = now_s
        if prev_now is not None:
            step = now_s - prev_now
            if step < 0.0:
                return self._problem(now_s, stamp, _fault(_K.CLOCK,
                    f'now_s went backwards by {-step * 1e3:.3g} ms'))
            if step > cfg.max_clock_step_s:
                return self._problem(now_s, stamp, _fault(_K.CLOCK,
                    f'now_s jumped {step * 1e3:.3g} ms, '
                    f'{round(step / cfg.control_period_s) - 1} control periods missed: a late '
                    f'cycle or a clock jump (max_clock_step_s {cfg.max_clock_step_s:g})'))
        if last is None:
            dt = _NAN
            self._last_stamp = stamp
        else:
            dt = stamp - last
            if dt > 0.0:
                self._last_stamp = stamp
                self._repeats = 0
            else:
                self._repeats += 1
                if self._repeats >= cfg.stale_cycles:
                    return self._problem(now_s, stamp, _fault(_K.STALE,
                        f'input stamp has not advanced for {self._repeats} cycles '
                        f'(stale_cycles {cfg.stale_cycles}, last {last:.6f} s)'))
        # Fall detection.
        limit = cfg.fall_angle_limit_rad
        if (abs(q[_LR]) > limit or abs(q[_RR]) > limit or abs(q[_LP]) > limit
                or abs(q[_RP]) > limit):
            for j in _ANKLES:
                if abs(q[j]) > limit:
                    return self._problem(now_s, stamp, _fault(_K.FALL,
                        f'{JOINT_NAMES[j]} angle {q[j]:.4g} rad beyond the limit '
                        f'{limit:g} rad'))
        cop = inputs.cop
        cop_x = cop.cop_x_in_base_m
        cop_y = cop.cop_y_in_base_m
        cop_ok = cop.valid and _ISFINITE(cop_x + cop_y)
        if cop_ok:
            self._low_cycles = 0
            if cop.at_edge:
                self._edge_run += 1
                if self._edge_run >= cfg.edge_cycles or state is _INIT:
                    return self._problem(now_s, stamp, _fault(_K.FALL,
                        f'CoP at the support polygon edge for {self._edge_run} cycles '
                        f'(margin {cop.margin_m * 1e3:.3g} mm, edge_cycles {cfg.edge_cycles})'))
            else:
                self._edge_run = 0
            zero = cfg.edge_zero_force_n
            # Each edge force summed from 0.0 in cell order, as `_low_edge` sums it.
            if (0.0 + cells[_H0] + cells[_H1] + cells[_H2] + cells[_H3] < zero
                    or 0.0 + cells[_T0] + cells[_T1] + cells[_T2] + cells[_T3] < zero
                    or 0.0 + cells[_L0] + cells[_L1] < zero
                    or 0.0 + cells[_R0] + cells[_R1] < zero):
                low_edge = self._low_edge(cells, zero)
            else:
                low_edge = ''
            # The rocking window: the CoP-valid cycles are numbered, and those with an edge
            # at zero kept while within the last `edge_zero_window_cycles`.
            cycle = self._valid_cycles + 1
            self._valid_cycles = cycle
            if low_edge:
                zero_cycles = self._zero_cycles
                zero_cycles.append(cycle)
                oldest = cycle - self._window_cycles
                while zero_cycles[0] <= oldest:
                    zero_cycles.popleft()
                self._zero_run += 1
                if self._zero_run >= cfg.edge_zero_cycles or state is _INIT:
                    return self._problem(now_s, stamp, _fault(_K.FALL,
                        f'{low_edge} at zero (< {zero:g} N) for {self._zero_run} '
                        f'cycles while the CoP is valid (edge_zero_cycles '
                        f'{cfg.edge_zero_cycles})'))
                if len(zero_cycles) >= cfg.edge_zero_window_max:
                    return self._problem(now_s, stamp, _fault(_K.FALL,
                        f'rocking: an edge force at zero (< {zero:g} N) in '
                        f'{len(zero_cycles)} of the last {self._window_cycles} cycles '
                        f'(edge_zero_window_max {cfg.edge_zero_window_max}; last: {low_edge})'))
            else:
                self._zero_run = 0
        else:
            self._edge_run = self._zero_run = 0
            self._low_cycles += 1
            if state is _INIT or self._low_cycles >= cfg.low_force_cycles:
                return self._problem(now_s, stamp, _fault(_K.LOW_FORCE,
                    f'CoP invalid for {self._low_cycles} cycles '
                    f'(low_force_cycles {cfg.low_force_cycles}): {cop.reason}'))
        th_s = _SIGN_S * 0.5 * (q[_LP] + q[_RP])
        om_s = _SIGN_S * 0.5 * (w[_LP] + w[_RP])
        th_f = _SIGN_F * 0.5 * (q[_LR] + q[_RR])
        om_f = _SIGN_F * 0.5 * (w[_LR] + w[_RR])
        self._last_planes = (th_s, om_s, th_f, om_f)
        lim = self._limits
        if state is _INIT:
            if not self._armed:
                return self._zero(stamp, 'waiting: start() not called', dt, th_s, th_f)
            self._posture = tuple(q)
            self._hold_start = now_s
            for ident in self._ident.values():
                ident.reset()
            self._enter(now_s, _HOLD, '')
            state = _HOLD
        q0 = self._posture
        hkp = cfg.hip_kp_nm_per_rad
        hkd = cfg.hip_kd_nms_per_rad
        eff = [0.0] * _N_JOINTS
        for j in (_SW, _SY):
            e = hkp * (q0[j] - q[j]) - hkd * w[j]
            eff[j] = e if -lim[j] <= e <= lim[j] else math.copysign(lim[j], e)
        sag = self._sag
        front = self._front
        if state is _HOLD:
            kp = cfg.hold_kp_nm_per_rad
            kd = cfg.hold_kd_nms_per_rad
            amp = cfg.hold_excitation_rad
            if amp:  # the identification's excitation: a sine on the setpoint
                held = now_s - self._hold_start
                x = amp * math.sin(4.0 * math.pi * held / cfg.hold_duration_s)
                shifted = list(q0)
                for j, sign in ((_LP, _SIGN_S), (_RP, _SIGN_S), (_LR, _SIGN_F),
                                (_RR, _SIGN_F)):
                    shifted[j] = q0[j] + sign * x
                ref: Sequence[float] = shifted
            else:
                ref = q0
            for j in _ANKLES:
                e = kp * (ref[j] - q[j]) - kd * w[j]
                eff[j] = e if -lim[j] <= e <= lim[j] else math.copysign(lim[j], e)
            tau_s = _SIGN_S * (eff[_LP] + eff[_RP])
            tau_f = _SIGN_F * (eff[_LR] + eff[_RR])
            if self._identifying:  # (not by default: the paper's hold costs nothing more)
                force = cop.total_force_z_n if cop_ok else _NAN
                self._ident['sagittal'].add(stamp, th_s, om_s, tau_s,
                                            cop_x if cop_ok else _NAN, force, amp)
                self._ident['frontal'].add(stamp, th_f, om_f, tau_f,
                                           cop_y if cop_ok else _NAN, force, amp)
            if now_s - self._hold_start < cfg.hold_duration_s:
                self._margins(cop, cop_ok, tau_s, tau_f)
                return self._command(stamp, eff, _HOLD, tau_s, tau_f, dt, th_s, th_f)
            # HOLD -> BALANCE: the law takes over from this sample, integral 0.
            if self._identifying:
                self._identify()
            for ctrl, th, om, tau in ((sag, th_s, om_s, tau_s), (front, th_f, om_f, tau_f)):
                ctrl.reset(0.0)
                if cfg.bumpless:
                    self._bumpless(ctrl, th, om, tau)
            self._enter(now_s, _BALANCE, '')
            tau_s = sag.torque_nm(th_s, om_s)
            tau_f = front.torque_nm(th_f, om_f)
            sag.last_torque_nm = tau_s
            front.last_torque_nm = tau_f
        else:
            if cop_ok and self._constrained:
                tau_s, tau_f = self._constrained_step(dt, th_s, om_s, th_f, om_f, cop)
                if sag.fault or front.fault:
                    return self._problem(now_s, stamp, _fault(
                        _K.INTERNAL, str(sag.fault or front.fault)))
            elif cop_ok:
                cop_form = self._cop_form
                tau_s = (sag.update(dt, th_s, om_s, None, None, cop_x)
                         if cop_form['sagittal'] else
                         self._law_step(sag, False, dt, th_s, om_s, cop_x, cop.total_force_z_n))
                tau_f = (front.update(dt, th_f, om_f, None, None, cop_y)
                         if cop_form['frontal'] else
                         self._law_step(front, False, dt, th_f, om_f, cop_y,
                                        cop.total_force_z_n))
                if sag.fault or front.fault:
                    why = str(sag.fault or front.fault)
                    return self._problem(now_s, stamp, _fault(_K.INTERNAL, why))
            else:  # the CoP is not trusted this cycle: the integral is held
                tau_s = sag.torque_nm(th_s, om_s)
                tau_f = front.torque_nm(th_f, om_f)
                sag.last_torque_nm = tau_s
                front.last_torque_nm = tau_f
        # The plane torque split equally, plus the HOLD PD on the left-right difference of
        # each ankle pair (the same term HOLD applies), so every joint is continuous at
        # the switch and the two feet keep their relative posture.
        kp = cfg.hold_kp_nm_per_rad
        kd = cfg.hold_kd_nms_per_rad
        for left, right, half in ((_LP, _RP, _SIGN_S * 0.5 * tau_s),
                                  (_LR, _RR, _SIGN_F * 0.5 * tau_f)):
            d = 0.5 * (kp * ((q0[left] - q[left]) - (q0[right] - q[right]))
                       - kd * (w[left] - w[right]))
            lim_j = lim[left]
            a = half + d
            b = half - d
            eff[left] = a if -lim_j <= a <= lim_j else math.copysign(lim_j, a)
            eff[right] = b if -lim_j <= b <= lim_j else math.copysign(lim_j, b)
        self._margins(cop, cop_ok, tau_s, tau_f)
        return self._command(stamp, eff, _BALANCE, tau_s, tau_f, dt, th_s, th_f)

    # -- helpers -------------------------------------------------------------------------

    def _constrained_step(self, dt: float, th_s: float, om_s: float, th_f: float,
                          om_f: float, cop: object) -> tuple[float, float]:
        """One law update per plane with the polygon bounds of the constrained law."""
        fz = cop.total_force_z_n  # type: ignore[attr-defined]
        margin = self._cop_margin_m
        torques = []
        for ctrl, lever, th, om, p_cop, plane in (
                (self._sag, self._lever_s, th_s, om_s, cop.cop_x_in_base_m,  # type: ignore[attr-defined]
                 'sagittal'),
                (self._front, self._lever_f, th_f, om_f, cop.cop_y_in_base_m,  # type: ignore[attr-defined]
                 'frontal')):
            bounds = lever.anchored_bounds(th, fz, margin, p_cop, self._anchor(plane))
            if self._cop_form[plane]:
                torques.append(ctrl.update(dt, th, om, None, None, p_cop, bounds))
            else:
                ratio = p_cop / ctrl.params.foot_half_length_m
                torques.append(ctrl.update(dt, th, om, 0.5 * fz * (1.0 - ratio),
                                           0.5 * fz * (1.0 + ratio), None, bounds))
        self.bound_active = (self._sag.bound_active, self._front.bound_active)
        return torques[0], torques[1]

    def _anchor(self, plane: str) -> float:
        """The plane torque whose effect this sample shows: the command of two cycles back."""
        return self._torque_history[0 if plane == 'sagittal' else 1][0]

    def _margins(self, cop: object, cop_ok: bool, tau_s: float, tau_f: float) -> None:
        """This cycle's tip warning per plane and the full margin's inputs, then the history.

        Per cycle only what the warning needs (the CoP's filtered rate and the three tests
        of `plane_margin`, written out with the same expressions so the warning is its to
        the bit); the full `margin` is computed from the kept inputs when read.
        """
        (anchor_s, last_s), (anchor_f, last_f) = self._torque_history
        self._torque_history = ((last_s, tau_s), (last_f, tau_f))
        self._margin_value = None
        if not cop_ok:
            self._cop_prev = None
            self._cop_rate = (0.0, 0.0)
            self._margin_inputs = None
            self.margin_warning = (False, False)
            return
        px = cop.cop_x_in_base_m  # type: ignore[attr-defined]
        py = cop.cop_y_in_base_m  # type: ignore[attr-defined]
        fz = cop.total_force_z_n  # type: ignore[attr-defined]
        prev = self._cop_prev
        if prev is None:
            rate_x = rate_y = 0.0
        else:  # the CoP's rate, low-pass filtered (nominal period)
            k = self._rate_gain
            inv = self._inv_period
            rate_x, rate_y = self._cop_rate
            rate_x += k * ((px - prev[0]) * inv - rate_x)
            rate_y += k * ((py - prev[1]) * inv - rate_y)
        self._cop_prev = (px, py)
        self._cop_rate = (rate_x, rate_y)
        th_s, _om_s, th_f, _om_f = self._last_planes
        self._margin_inputs = (px, py, tau_s, tau_f, th_s, th_f, fz, anchor_s, anchor_f,
                               rate_x, rate_y)
        if not fz > 0.0:
            self.margin_warning = (False, False)
            return
        # abs(x) written as a comparison (the same value, without the call)
        horizon, frac = self._warn_common
        half, edge, k_lever = self._warn_s
        ahead = px + horizon * rate_x
        if (half - (px if px >= 0.0 else -px) < edge
                or half - (ahead if ahead >= 0.0 else -ahead) < edge):
            warn_s = True
        else:
            gain = fz / (1.0 + k_lever * _COS(th_s))
            if tau_s >= 0.0:
                bound = anchor_s + (px + half) * gain
                warn_s = bound - tau_s < frac * (bound if bound >= 0.0 else -bound)
            else:
                bound = anchor_s + (px - half) * gain
                warn_s = tau_s - bound < frac * (bound if bound >= 0.0 else -bound)
        half, edge, k_lever = self._warn_f
        ahead = py + horizon * rate_y
        if (half - (py if py >= 0.0 else -py) < edge
                or half - (ahead if ahead >= 0.0 else -ahead) < edge):
            warn_f = True
        else:
            gain = fz / (1.0 + k_lever * _COS(th_f))
            if tau_f >= 0.0:
                bound = anchor_f + (py + half) * gain
                warn_f = bound - tau_f < frac * (bound if bound >= 0.0 else -bound)
            else:
                bound = anchor_f + (py - half) * gain
                warn_f = tau_f - bound < frac * (bound if bound >= 0.0 else -bound)
        self.margin_warning = (warn_s, warn_f)

    @property
    def margin(self) -> tuple[PlaneMargin, PlaneMargin]:
        """(sagittal, frontal) `PlaneMargin` of the last update (computed on first read)."""
        value = self._margin_value
        if value is None:
            inputs = self._margin_inputs
            if inputs is None:
                value = (NO_MARGIN, NO_MARGIN)
            else:
                px, py, tau_s, tau_f, th_s, th_f, fz, anchor_s, anchor_f, rate_x, rate_y = inputs
                cfg = self._margin_cfg
                value = (plane_margin(self._lever_s, cfg, px, tau_s, th_s, fz, anchor_s, True,
                                      rate_x),
                         plane_margin(self._lever_f, cfg, py, tau_f, th_f, fz, anchor_f, True,
                                      rate_y))
            self._margin_value = value
        return value

    @staticmethod
    def _low_edge(cells: Sequence[float], zero: float) -> str:
        """The first support edge whose force is below `zero`, as text ('' if none)."""
        for label, cell_idx in SUPPORT_EDGES:
            force = 0.0
            for i in cell_idx:
                force += cells[i]
            if force < zero:
                return f'{label} force {force:.3g} N'
        return ''

    @staticmethod
    def _law_step(ctrl: BalanceController, cop_form: bool, dt: float, theta: float,
                  omega: float, p_cop: float, total_n: float) -> float:
        """One law update from the whole CoP (CoP form) or its two-edge equivalent forces."""
        if cop_form:
            return ctrl.update(dt, theta, omega, None, None, p_cop)
        # The two edge forces at -l, +l with the measured total and CoP.
        ratio = p_cop / ctrl.params.foot_half_length_m
        return ctrl.update(dt, theta, omega, heel_n=0.5 * total_n * (1.0 - ratio),
                           toe_n=0.5 * total_n * (1.0 + ratio))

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

    def _effective_law(self, plane: str, law: BalanceLaw) -> BalanceLaw:
        """The law the controller runs: the joint limits and anti-windup applied."""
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
        return dataclasses.replace(law, torque_limit_nm=plane_limit,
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

    def _map_names(self, names: object) -> None:
        """Cache how the inputs' joint order maps onto JOINT_NAMES (or why it cannot)."""
        # A copy: a caller reusing (and reordering) one list must not keep a stale mapping.
        self._in_names = tuple(names) if isinstance(names, (list, tuple)) else names
        self._in_error = None
        self._in_idx = None
        try:
            given: tuple[str, ...] = tuple(names)  # type: ignore[arg-type]
        except TypeError:
            given = ()
        if given == JOINT_NAMES:
            return
        if len(given) != _N_JOINTS or sorted(given) != sorted(JOINT_NAMES):
            self._in_error = _fault(
                _K.BAD_INPUT, f'joint names {given!r} are not the joints {JOINT_NAMES}')
            return
        self._in_idx = tuple(given.index(n) for n in JOINT_NAMES)

    @staticmethod
    def _non_finite(now_s: object, inputs: SupervisorInputs) -> Fault:
        """Name the first non-finite (or non-numeric) value of the inputs."""
        groups = (('now_s', (now_s,)), ('stamp_s', (inputs.stamp_s,)),
                  ('position_rad', inputs.position_rad), ('velocity_radps', inputs.velocity_radps),
                  ('cell_forces_n', inputs.cell_forces_n))
        for name, values in groups:
            for i, v in enumerate(values):
                try:
                    ok = _ISFINITE(v)  # type: ignore[arg-type]  # any object: TypeError below
                except TypeError:
                    return _fault(_K.BAD_INPUT, f'{name}[{i}] is not a number: {v!r}')
                if not ok:
                    return _fault(_K.NON_FINITE, f'{name}[{i}] = {v!r}')
        return _fault(_K.NON_FINITE, 'the inputs sum to a non-finite value')

    def _enter(self, t: float, state: SupervisorState, reason: Fault | str) -> None:
        self.state = state
        self.fault_reason = reason if state in (_FAULT, _ESTOP) else ''
        self.transitions.append((t, state, reason))

    def _problem(self, now_s: float, stamp: float, reason: Fault) -> SupervisorCommand:
        """A bad cycle: FAULT (latched) from HOLD / BALANCE; INIT waits with the reason."""
        if self.state is _INIT:
            return self._zero(stamp, f'waiting: {reason}')
        if self.state not in (_FAULT, _ESTOP):
            self._enter(now_s, _FAULT, reason)
        return self._zero(stamp, self.fault_reason)

    def _zero(self, stamp: float, reason: str, dt: float = _NAN, th_s: float = _NAN,
              th_f: float = _NAN) -> SupervisorCommand:
        self._margin_inputs = None
        self._margin_value = None
        self.margin_warning = (False, False)
        self.bound_active = (False, False)
        self._torque_history = _ZERO_HISTORY
        self._cop_prev = None
        self._cop_rate = (0.0, 0.0)
        return _make_command(stamp, self.joint_names, _ZERO_EFFORT, False, self.state, reason,
                             0.0, 0.0, self._sag.integral, self._front.integral, dt, th_s,
                             th_f)

    def _command(self, stamp: float, eff: list[float], state: SupervisorState, tau_s: float,
                 tau_f: float, dt: float, th_s: float, th_f: float) -> SupervisorCommand:
        out = self._out_idx
        effort = tuple(eff) if out is None else tuple(eff[i] for i in out)
        return _make_command(stamp, self.joint_names, effort, True, state, '', tau_s, tau_f,
                             self._sag.integral, self._front.integral, dt, th_s, th_f)
