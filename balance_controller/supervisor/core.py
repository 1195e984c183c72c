"""The balance supervisor: law (20) in both planes, hip PD, the state machine, one call a cycle.

`BalanceSupervisor.update` is the cycle: the input checks, the state machine's per-cycle
transitions and the torques, written as one function on purpose (it runs every control
period on the loop's hot path, and every call it does not make is time the cycle keeps;
`bench/run.py --only supervisor` measures it), which is why this module is longer than the
others. What is not per cycle lives beside it: the operator's requests and the laws
(`control.py`), the stability margin (`margin.py`), the checks' fault texts
(`checks.py`), the joint and cell indices (`layout.py`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from balance_controller.control_law.controller import BalanceController
from balance_controller.control_law.ground import GroundObserver, upright_cop_m
from balance_controller.control_law.laws import BalanceLaw
from balance_controller.control_law.push import PushObserver
from balance_controller.fast_init import positional_maker
from balance_controller.identification import HoldEstimate, HoldIdentifier, excitation_rad
from balance_controller.supervisor.checks import (
    joint_order,
    non_finite_fault,
    supervisor_fault,
)
from balance_controller.supervisor.checks import low_edge as _low_edge
from balance_controller.supervisor.config import (
    PLANES,
    SupervisorCommand,
    SupervisorConfig,
    SupervisorInputs,
    SupervisorState,
)
from balance_controller.supervisor.control import LAW_FIELDS, SupervisorControl
from balance_controller.supervisor.layout import (
    ANKLES,
    HEEL_CELLS,
    LATERAL_SWAY,
    LEFT_EDGE_CELLS,
    LEFT_PITCH,
    LEFT_ROLL,
    LEG_SWING,
    N_CELLS,
    N_JOINTS,
    RIGHT_EDGE_CELLS,
    RIGHT_PITCH,
    RIGHT_ROLL,
    SIGN_FRONTAL,
    SIGN_SAGITTAL,
    SUPPORT_EDGES,
    TOE_CELLS,
)
from balance_controller.supervisor.margin import NO_MARGIN, ZERO_TORQUE_HISTORY, MarginTracker
from biped_common.faults import Fault, FaultKind
from biped_common.joints import JOINT_NAMES

__all__ = ['LAW_FIELDS', 'NO_MARGIN', 'SUPPORT_EDGES', 'BalanceSupervisor']

_INIT = SupervisorState.INIT
_HOLD = SupervisorState.HOLD
_BALANCE = SupervisorState.BALANCE
_FAULT = SupervisorState.FAULT
_ESTOP = SupervisorState.ESTOP
_NAN = math.nan
_K = FaultKind
_ISFINITE = math.isfinite
_N_JOINTS = N_JOINTS
_N_CELLS = N_CELLS
_ZERO_EFFORT = (0.0,) * _N_JOINTS
# Canonical joint indices (JOINT_NAMES order), short: the cycle reads them every period.
_LR, _RR, _LP, _RP, _SW, _SY = (LEFT_ROLL, RIGHT_ROLL, LEFT_PITCH, RIGHT_PITCH, LEG_SWING,
                                LATERAL_SWAY)
_ANKLES = ANKLES
_SIGN_S = SIGN_SAGITTAL
_SIGN_F = SIGN_FRONTAL
(_H0, _H1, _H2, _H3), (_T0, _T1, _T2, _T3), (_L0, _L1), (_R0, _R1) = (
    HEEL_CELLS, TOE_CELLS, LEFT_EDGE_CELLS, RIGHT_EDGE_CELLS)
_ZERO_HISTORY = ZERO_TORQUE_HISTORY
#: SupervisorCommand(*fields) without the frozen __init__'s per-field cost (every cycle).
_make_command = positional_maker(SupervisorCommand)
_fault = supervisor_fault


class BalanceSupervisor(SupervisorControl, MarginTracker):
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
        ground: plane -> its `GroundObserver` (the constrained law with
            ``ground_observer='on'``; else empty).
        push: plane -> its `PushObserver` (the constrained law with
            ``push_observer='on'`` and its ground observer on, which tells a slope step
            from a push; else empty).
    """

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
        self.ground: dict[str, GroundObserver] = (
            {p: GroundObserver(config.params(p), config.plant_damping_nms_per_rad,
                               max_dt_s=config.max_dt_s) for p in PLANES}
            if self._constrained and config.ground_observer == 'on' else {})
        #: (sagittal, frontal) observers, or None: the cycle's one test
        self._ground = ((self.ground['sagittal'], self.ground['frontal'])
                        if self.ground else None)
        self.push: dict[str, PushObserver] = (
            {p: PushObserver(config.params(p), config.plant_damping_nms_per_rad,
                             max_dt_s=config.max_dt_s,
                             cell_bandwidth_radps=config.push_cell_bandwidth_radps)
             for p in PLANES}
            if self._ground is not None and config.push_observer == 'on' else {})
        #: (sagittal, frontal) push observers, or None
        self._push = (self.push['sagittal'], self.push['frontal']) if self.push else None
        self._init_margin(config)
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
            return self._problem(now_s, stamp, non_finite_fault(now_s, inputs))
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
            # Each edge force summed from 0.0 in cell order, as `checks.low_edge` sums it.
            if (0.0 + cells[_H0] + cells[_H1] + cells[_H2] + cells[_H3] < zero
                    or 0.0 + cells[_T0] + cells[_T1] + cells[_T2] + cells[_T3] < zero
                    or 0.0 + cells[_L0] + cells[_L1] < zero
                    or 0.0 + cells[_R0] + cells[_R1] < zero):
                low_edge = _low_edge(cells, zero)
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
                x = excitation_rad(amp, held, cfg.hold_duration_s)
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
            for observer in self.ground.values():
                observer.reset()
            for push in self.push.values():
                push.reset()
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
                law_s, law_f = th_s, th_f
                if self._ground is not None:
                    law_s, om_s, law_f, om_f = self._observed(dt, th_s, om_s, th_f, om_f)
                if self._push is not None:  # no torque from it without a CoP to bound it
                    self._push[0].hold(law_s, om_s)
                    self._push[1].hold(law_f, om_f)
                if self._constrained:
                    om_s = self._damped_rate('sagittal', sag, om_s)
                    om_f = self._damped_rate('frontal', front, om_f)
                tau_s = sag.torque_nm(law_s, om_s)
                tau_f = front.torque_nm(law_f, om_f)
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
        if self._ground is None:
            law_s, rate_s, law_f, rate_f = th_s, om_s, th_f, om_f
            shift_s = shift_f = 0.0
        else:  # the law on the body in space, its CoP set point on the observed slope
            law_s, rate_s, law_f, rate_f = self._observed(dt, th_s, om_s, th_f, om_f)
            shift_s = upright_cop_m(self._sag.params, self._ground[0].ground_angle_rad, fz)
            shift_f = upright_cop_m(self._front.params, self._ground[1].ground_angle_rad, fz)
        for i, (ctrl, lever, th, law_th, om, joint_om, p_cop, shift, plane) in enumerate((
                (self._sag, self._lever_s, th_s, law_s, rate_s, om_s, cop.cop_x_in_base_m,  # type: ignore[attr-defined]
                 shift_s, 'sagittal'),
                (self._front, self._lever_f, th_f, law_f, rate_f, om_f, cop.cop_y_in_base_m,  # type: ignore[attr-defined]
                 shift_f, 'frontal'))):
            anchor = self._anchor(plane)
            bounds: tuple[float, float] = lever.anchored_bounds(th, fz, margin, p_cop, anchor)
            if self._ground is not None:
                bounds = self._friction_safe(bounds, plane)
            ff = 0.0
            if self._push is not None:
                ff = self._push_feedforward(i, dt, law_th, om, joint_om, anchor, p_cop * fz,
                                            th)
                if ff:  # the law's share bounded so that law + ff stays inside the bounds
                    bounds = self._shifted(ctrl, bounds, ff)
            om = self._damped_rate(plane, ctrl, om)
            if self._cop_form[plane]:
                tau = ctrl.update(dt, law_th, om, None, None, p_cop - shift, bounds)
            else:
                ratio = (p_cop - shift) / ctrl.params.foot_half_length_m
                tau = ctrl.update(dt, law_th, om, 0.5 * fz * (1.0 - ratio),
                                  0.5 * fz * (1.0 + ratio), None, bounds)
            torques.append(tau + ff if ff and not ctrl.fault else tau)
        self.bound_active = (self._sag.bound_active, self._front.bound_active)
        return torques[0], torques[1]

    def _push_feedforward(self, index: int, dt: float, body_angle: float, body_rate: float,
                          joint_rate: float, applied: float, cop_moment: float = _NAN,
                          ankle_angle: float = _NAN) -> float:
        """The push observer's update of one plane; its feed-forward torque, N·m.

        `cop_moment` is the measured CoP times the vertical force (N·m), `ankle_angle` the
        measured ankle angle: the cells' measurement of the observer
        (`push_cell_bandwidth_radps`).

        While the plane's ground observer follows a ground step (the body's angle then the
        model's propagation, not a measurement) the push observer is held on it instead.
        """
        assert self._push is not None
        push = self._push[index]
        if self._ground is not None and self._ground[index].moving:
            push.hold(body_angle, body_rate)
            return 0.0
        return push.update(dt, body_angle, joint_rate, applied, cop_moment, ankle_angle)

    @staticmethod
    def _shifted(ctrl: BalanceController, bounds: tuple[float, float],
                 ff: float) -> tuple[float, float]:
        """The bounds of the law's share when `ff` is added to it: within the joints' limit."""
        lo, hi = bounds
        limit = ctrl.law.torque_limit_nm
        if limit is not None:
            lo = max(lo, -limit)
            hi = min(hi, limit)
        return lo - ff, hi - ff

    def _friction_safe(self, bounds: tuple[float, float], plane: str) -> tuple[float, float]:
        """The bounds that also hold if the joint stops (its friction vanishing at once).

        The measured CoP shows the net torque ``anchor - friction``; when the ground stops
        under a moving joint its friction goes within the cycle, while the command meets
        the joint two cycles later: the CoP then moves by ``a friction / F_z`` (42 mm at the
        end of a 0.45 rad step on the mock). The torques kept are those whose CoP is inside
        with the friction and without it: the anchored bounds anchored on the net torque
        are the bounds moved by ``-friction``, so the intersection keeps the side the
        friction's going would push past (an empty one is left to the controller).
        """
        assert self._ground is not None
        if plane == 'sagittal':
            friction = self._ground[0].friction_nm(self._last_planes[1])
        else:
            friction = self._ground[1].friction_nm(self._last_planes[3])
        lo, hi = bounds
        if friction > 0.0:
            return lo, hi - friction
        return lo - friction, hi

    def _observed(self, dt: float, th_s: float, om_s: float, th_f: float,
                  om_f: float) -> tuple[float, float, float, float]:
        """The ground observers' update; the body's (angle, rate) in space per plane.

        Each observer is given this sample's ankle angle and rate and the plane torque the
        sample shows (`_anchor`); a refused update (a dt outside the range) leaves the
        ankle's state plus the ground held.
        """
        assert self._ground is not None
        sag, front = self._ground
        (anchor_s, _), (anchor_f, _) = self._torque_history  # `_anchor` of each plane
        if sag.update(dt, th_s, om_s, anchor_s):
            th_s, om_s = sag.body_angle_rad, sag.body_rate_radps
        else:
            th_s += sag.ground_angle_rad
        if front.update(dt, th_f, om_f, anchor_f):
            th_f, om_f = front.body_angle_rad, front.body_rate_radps
        else:
            th_f += front.ground_angle_rad
        return th_s, om_s, th_f, om_f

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

    def _map_names(self, names: object) -> None:
        """Cache how the inputs' joint order maps onto JOINT_NAMES (or why it cannot)."""
        # A copy: a caller reusing (and reordering) one list must not keep a stale mapping.
        self._in_names = tuple(names) if isinstance(names, (list, tuple)) else names
        self._in_idx, self._in_error = joint_order(names)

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
