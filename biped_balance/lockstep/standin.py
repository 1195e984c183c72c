"""Temporary stand-in of balance_controller.supervisor (same call shape) until it lands."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from balance_controller.control_law import BalanceController, BalanceLaw
from balance_controller.model.joints import (
    FRONTAL_JOINTS,
    JOINT_NAMES,
    SAGITTAL_JOINTS,
    joint_torques_nm,
    plane_angle_rad,
)
from balance_controller.model.params import PlaneParams

PLANES = ('sagittal', 'frontal')


class SupervisorState(enum.StrEnum):
    """States (DESIGN §6)."""

    INIT = 'init'
    HOLD = 'hold'
    BALANCE = 'balance'
    FAULT = 'fault'
    ESTOP = 'estop'


@dataclass(frozen=True)
class SupervisorConfig:
    """Subset of the supervisor's configuration."""

    sagittal_law: BalanceLaw
    frontal_law: BalanceLaw
    sagittal_params: PlaneParams
    frontal_params: PlaneParams
    hold_duration_s: float = 2.0
    hold_kp_nm_per_rad: float = 10.0
    hold_kd_nms_per_rad: float = 0.2
    hip_kp_nm_per_rad: float = 10.0
    hip_kd_nms_per_rad: float = 0.2
    auto_start: bool = True


@dataclass(frozen=True, slots=True)
class SupervisorInputs:
    """One cycle's measurements."""

    stamp_s: float
    joint_names: tuple[str, ...]
    position_rad: tuple[float, ...]
    velocity_radps: tuple[float, ...]
    cop: Any
    cell_forces_n: tuple[float, ...]
    sensors_valid: bool
    upstream_faults: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class SupervisorCommand:
    """One cycle's command."""

    stamp_s: float
    joint_names: tuple[str, ...]
    effort_nm: tuple[float, ...]
    enabled: bool
    state: SupervisorState
    reason: str
    sagittal_torque_nm: float
    frontal_torque_nm: float
    sagittal_integral: float
    frontal_integral: float
    dt_s: float
    sagittal_theta_rad: float = math.nan
    frontal_theta_rad: float = math.nan


_JOINTS = {'sagittal': SAGITTAL_JOINTS, 'frontal': FRONTAL_JOINTS}


class BalanceSupervisor:
    """Two BalanceControllers (one per plane) behind the supervisor's call shape."""

    def __init__(self, config: SupervisorConfig, joint_names=JOINT_NAMES) -> None:
        self.config = config
        self.joint_names = tuple(joint_names)
        self._idx = {j: i for i, j in enumerate(self.joint_names)}
        self.ctrl = {p: BalanceController(getattr(config, f'{p}_law'),
                                          getattr(config, f'{p}_params'))
                     for p in PLANES}
        self.state = SupervisorState.INIT
        self.fault_reason = ''
        self.transitions: list[tuple[float, str, str]] = []
        self._q0: tuple[float, ...] | None = None
        self._t_hold = 0.0
        self._last_t: float | None = None
        self._started = config.auto_start

    def _go(self, t: float, state: SupervisorState, reason: str = '') -> None:
        self.state = state
        self.transitions.append((t, str(state), reason))

    def start(self) -> str | None:
        """Accept a start in INIT."""
        if self.state != SupervisorState.INIT:
            return f'cannot start in {self.state}'
        self._started = True
        return None

    def stop(self, reason: str = 'estop requested') -> None:
        """ESTOP (latched)."""
        self.fault_reason = reason
        self._go(self._last_t or 0.0, SupervisorState.ESTOP, reason)

    def reset(self) -> str | None:
        """FAULT/ESTOP -> INIT."""
        if self.state not in (SupervisorState.FAULT, SupervisorState.ESTOP):
            return f'nothing to reset in {self.state}'
        self.fault_reason = ''
        self._q0 = None
        self._go(self._last_t or 0.0, SupervisorState.INIT, 'reset')
        return None

    def set_gains(self, plane: str, **gains: float) -> str | None:
        """Not validated in the stand-in."""
        return 'the stand-in does not change gains'

    def update(self, now_s: float, inputs: SupervisorInputs) -> SupervisorCommand:
        """One cycle."""
        t = inputs.stamp_s
        dt = math.nan if self._last_t is None else t - self._last_t
        self._last_t = t
        n = len(self.joint_names)
        q = inputs.position_rad
        v = inputs.velocity_radps
        idx = self._idx
        theta = {p: plane_angle_rad(p, q[idx[_JOINTS[p][0]]], q[idx[_JOINTS[p][1]]])
                 for p in PLANES}
        dtheta = {p: plane_angle_rad(p, v[idx[_JOINTS[p][0]]], v[idx[_JOINTS[p][1]]])
                  for p in PLANES}
        st = self.state
        if st in (SupervisorState.HOLD, SupervisorState.BALANCE) and (
                inputs.upstream_faults or not inputs.sensors_valid
                or (st == SupervisorState.BALANCE and not inputs.cop.valid)):
            reason = (inputs.upstream_faults[0] if inputs.upstream_faults
                      else 'sensors invalid' if not inputs.sensors_valid else 'cop invalid')
            self.fault_reason = reason
            self._go(t, SupervisorState.FAULT, reason)
        elif st == SupervisorState.INIT and self._started and inputs.sensors_valid \
                and not inputs.upstream_faults and inputs.cop.valid:
            self._q0 = tuple(q)
            self._t_hold = t
            for c in self.ctrl.values():
                c.reset()
            self._go(t, SupervisorState.HOLD, '')
        st = self.state
        effort = [0.0] * n
        tau = {'sagittal': 0.0, 'frontal': 0.0}
        cfg = self.config
        if st == SupervisorState.HOLD and t - self._t_hold >= cfg.hold_duration_s:
            for p in PLANES:  # bumpless: theta_d so that the law gives the HOLD torque now
                lj, rj = _JOINTS[p]
                hold = [cfg.hold_kp_nm_per_rad * (self._q0[idx[j]] - q[idx[j]])
                        - cfg.hold_kd_nms_per_rad * v[idx[j]] for j in (lj, rj)]
                from balance_controller.model.joints import plane_torque_nm
                tau_now = plane_torque_nm(p, hold[0], hold[1])
                c = self.ctrl[p]
                c.reset(0.0, c.theta_d_for_torque(theta[p], dtheta[p], tau_now))
            self._go(t, SupervisorState.BALANCE, '')
            st = self.state
        if st == SupervisorState.HOLD:
            for i in range(n):
                effort[i] = (cfg.hold_kp_nm_per_rad * (self._q0[i] - q[i])
                             - cfg.hold_kd_nms_per_rad * v[i])
        elif st == SupervisorState.BALANCE:
            cop = {'sagittal': inputs.cop.cop_x_in_base_m, 'frontal': inputs.cop.cop_y_in_base_m}
            total = inputs.cop.total_force_z_n
            for p in PLANES:
                c = self.ctrl[p]
                step = dt if dt > 0 else 0.001
                if c.law.kind.cop_form:
                    tau[p] = c.update(step, theta[p], dtheta[p], cop_m=cop[p])
                else:
                    half = c.params.foot_half_length_m
                    heel = 0.5 * total * (1.0 - cop[p] / half)
                    toe = 0.5 * total * (1.0 + cop[p] / half)
                    tau[p] = c.update(step, theta[p], dtheta[p], heel_n=heel, toe_n=toe)
                left, right = joint_torques_nm(p, tau[p])
                effort[idx[_JOINTS[p][0]]] = left
                effort[idx[_JOINTS[p][1]]] = right
            for j in ('leg_swing', 'lateral_sway'):
                i = idx[j]
                effort[i] = (cfg.hip_kp_nm_per_rad * (self._q0[i] - q[i])
                             - cfg.hip_kd_nms_per_rad * v[i])
        enabled = st in (SupervisorState.HOLD, SupervisorState.BALANCE)
        return SupervisorCommand(t, self.joint_names, tuple(effort), enabled, st,
                                 self.fault_reason, tau['sagittal'], tau['frontal'],
                                 self.ctrl['sagittal'].integral,
                                 self.ctrl['frontal'].integral, dt,
                                 theta['sagittal'], theta['frontal'])
