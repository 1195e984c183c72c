"""Supervisor states, configuration (validated) and the plain-data inputs and command."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Final

from balance_controller.control_law.constrained import (
    CONTROL_LAWS,
    DEFAULT_CONSTRAINED_DAMPING_DEADBAND_RADPS,
    DEFAULT_CONSTRAINED_DAMPING_RATIO,
    DEFAULT_COP_MARGIN_M,
    MAX_CONSTRAINED_DAMPING_DEADBAND_RADPS,
    MAX_CONSTRAINED_DAMPING_RATIO,
    MarginConfig,
)
from balance_controller.control_law.ground import GROUND_OBSERVER_MODES
from balance_controller.control_law.laws import BalanceLaw, LawKind
from balance_controller.control_law.push import (
    DEFAULT_CELL_BANDWIDTH_RADPS,
    MAX_CELL_BANDWIDTH_RADPS,
    PUSH_OBSERVER_MODES,
)
from balance_controller.cop_estimator.estimator import CopEstimate
from balance_controller.supervisor.gains import (
    gain_value_refusal,
    sampling_refusal,
    stability_refusal,
)
from biped_common.joints import JOINT_NAMES
from biped_common.model.params import PlaneParams
from biped_common.validation import (
    check_finite_tuple,
    check_in_range,
    check_int_in_range,
    check_non_negative,
    check_positive,
)

#: The two planes, in the order the supervisor reports them.
PLANES: Final[tuple[str, str]] = ('sagittal', 'frontal')

#: Per-joint torque limits, N·m, JOINT_NAMES order: the bridge's D/A limits
#: (config/hardware_bridge.yaml `dac.torque_limit_nm`).
DEFAULT_TORQUE_LIMIT_NM: Final[tuple[float, ...]] = (2.5, 2.5, 1.2, 1.2, 4.0, 4.0)

#: Viscous damping of one plane's drives (two ankles x 0.15 N·m·s/rad, the mock's
#: identified friction), added to K_d in the stability check only.
DEFAULT_PLANT_DAMPING_NMS_PER_RAD: Final[float] = 0.3

#: The law (20) gains of the paper's Sec. 4.2 experiment (K_d = 0.001, K_p = 20, K_f = 90).
PAPER_PILOT_LAW: Final[BalanceLaw] = BalanceLaw(kind=LawKind.GC_COP, kd=0.001, kp=20.0,
                                                kf=90.0)

#: What `gravity_model` accepts.
GRAVITY_MODELS: Final[tuple[str, str]] = ('model', 'identified')

#: What `unstable_gains` accepts.
UNSTABLE_GAIN_POLICIES: Final[tuple[str, str]] = ('refuse', 'warn')


class SupervisorState(enum.StrEnum):
    """The supervisor's states (docs/supervisor.md)."""

    INIT = 'init'
    HOLD = 'hold'
    BALANCE = 'balance'
    FAULT = 'fault'
    ESTOP = 'estop'


@dataclass(frozen=True)
class SupervisorConfig:
    """Everything the supervisor needs, validated on construction (ValueError naming the field).

    Attributes:
        sagittal_law: law of the sagittal plane (ankle pitch), e.g. law (20).
        frontal_law: law of the frontal plane (ankle roll).
        sagittal_params: model parameters of the sagittal plane (M g L, l, I).
        frontal_params: model parameters of the frontal plane.
        hold_duration_s: time in HOLD before BALANCE, s (the paper's 2 s).
        hold_kp_nm_per_rad: per ankle joint PD stiffness in HOLD, N·m/rad.
        hold_kd_nms_per_rad: per ankle joint PD damping in HOLD, N·m·s/rad.
        hip_kp_nm_per_rad: PD stiffness holding leg_swing and lateral_sway on the posture
            captured at INIT -> HOLD, in HOLD and BALANCE, N·m/rad.
        hip_kd_nms_per_rad: PD damping of the hip joints, N·m·s/rad.
        auto_start: INIT -> HOLD on the first valid inputs; False: wait for `start()`.
        bumpless: choose theta_d at HOLD -> BALANCE (and on `set_gains` in BALANCE) so the
            plane torque is continuous; False uses the law's own theta_d_rad.
        torque_limit_nm: per-joint symmetric torque limit, N·m, JOINT_NAMES order (a plane's
            law is limited to twice the smaller limit of its two ankles, with the law's
            conditional-integration anti-windup).
        integral_limit: |integral| bound of both laws (anti-windup, on top of the
            conditional integration at the torque limit); None (default) = per plane
            ``(plane torque limit + M g L + K_p * 2 * fall_angle_limit_rad) / K_f``: enough
            to cancel the full torque, the gravity moment and the PD term anywhere in the
            allowed angle range, no more (a law's own integral_limit takes precedence).
        max_dt_s: a measured dt above this (or <= 0) does not advance the integral, s.
        max_clock_step_s: `now_s` advancing more than this between two updates, or going
            backwards, is a FAULT 'clock: ...' (a jump must not skip HOLD), s.
        max_input_age_s: inputs whose stamp is older than now_s by more than this -> FAULT.
        stale_cycles: a stamp that does not advance for this many cycles in a row -> FAULT.
        fall_angle_limit_rad: any ankle joint angle with |q| beyond this -> FAULT.
        edge_cycles: CoP `at_edge` this many cycles in a row -> FAULT.
        edge_zero_force_n: an edge of the support (heel, toe, left, right) carrying less
            than this while the CoP is valid (the rest carries the weight) is "at zero", N.
        edge_zero_cycles: an edge at zero this many cycles in a row -> FAULT.
        low_force_cycles: an invalid CoP (low force, bad estimate) in HOLD or BALANCE this
            many cycles in a row -> FAULT (before that the integral is held).
        edge_zero_window_cycles: the window of the rocking check, cycles.
        edge_zero_window_max: an edge at zero force in this many cycles of the last
            `edge_zero_window_cycles` (not necessarily in a row: a robot rocking heel to
            toe) -> FAULT.
        plant_damping_nms_per_rad: the drives' viscous damping per plane, added to K_d in
            the stability check (not to the law).
        unstable_gains: 'refuse' (default): gains with an unstable linearised loop are
            refused; 'warn': accepted, the reason kept in `BalanceSupervisor.gain_warnings`.
            Unstable means: not Routh-Hurwitz stable, or a closed-loop mode too fast for
            the sampling (|lambda| `control_period_s` > `gains.MAX_MODE_TIMES_PERIOD`).
        control_period_s: the loop's nominal period, s (the sampling check of the gains;
            the integral always uses the measured dt).
        gravity_model: the M g L of the gravity compensation: 'model' (default: the model
            parameters') or 'identified' (each plane's estimate from the hold, when it is
            identified within `identification_max_relative_ci`; else the model's, the
            reason in `BalanceSupervisor.identification`).
        hold_excitation_rad: amplitude of a sine added to the ankle PD setpoint in HOLD
            (two periods over `hold_duration_s`, both planes, the second faded to zero so
            the body is handed over still: `identification.excitation_rad`), which the
            identification needs (0, default: none; the hold as the paper's).
        identification_max_relative_ci: the 95 % half-width of an identified M g L must be
            at most this fraction of it.
        control_law: 'paper' (default): the laws as configured, limited by the joints'
            torque limits; 'constrained': in BALANCE each plane's torque is also bounded
            so that the CoP it implies (measured vertical force, the model's lever: see
            `control_law.constrained`) stays inside the support polygon shrunk by
            `cop_margin_m`, the integral stopping while the bound holds
            (docs/constrained-law.md).
        cop_margin_m: the constrained law's margin inside each support edge, m (>= 0 and
            below either plane's half length).
        constrained_damping_ratio: the constrained law's damping: in BALANCE each plane's
            K_d is at least ``2 ratio sqrt(K_p I)``, the K_d that gives the ankle loop this
            damping ratio (`control_law.constrained.damping_gain_nms_per_rad`; a law's own
            larger K_d is kept); 0: the laws' K_d as configured. In [0, 10]; the paper's law
            ignores it.
        constrained_damping_deadband_radps: the added damping (beyond the law's own K_d)
            acts on the ankle rate beyond this dead band only (`control_law.constrained.
            damped_rate_radps`), rad/s, in [0, 10]: the slow ankle motion of normal
            balancing gets none, a fall's fast swing all of it.
        ground_observer: the constrained law's ground: 'on' (default): each plane's
            `control_law.ground.GroundObserver` follows a sudden slope step from the ankle
            angle and the applied torque, and the law acts on the observed body angle and
            rate in space, its CoP set point shifted by the observed slope (`upright_cop_m`:
            the body upright in space at rest); 'off': its PD, damping and gravity
            compensation act on the ankle angle, its CoP set point is the law's. Normal
            balancing is the same either way (the observer leaves the ankle angle as it is
            until a step). The paper's law ignores it.
        push_observer: the constrained law's push observer: 'on' (default): each plane's
            `control_law.push.PushObserver` estimates the external moment on the body from
            the body angle and the applied torque, and the sudden part of it beyond a dead
            band is fed forward within the polygon bounds; 'off': no feed-forward, the law
            as before. It runs only with the ground observer on (whose moving mode tells a
            sudden slope step, which the push observer would read as a blow, from a push);
            the paper's law ignores it.
        push_cell_bandwidth_radps: the push observer's second measurement: the rate at
            which its external moment follows the one the load cells show (the foot's
            moment balance: the measured CoP times the vertical force, the transmitted
            torque, the body's equation; `control_law.push`), rad/s, in
            [0, MAX_CELL_BANDWIDTH_RADPS]; 0: the body's angle alone (as before).
        margin_warn_edge_fraction: the stability margin warns of a tip when the CoP is
            within this fraction of the half length of an edge.
        margin_warn_headroom_fraction: ... or when the torque's headroom to the no-tip
            bound is below this fraction of the bound.
        margin_horizon_s: ... or when the CoP extrapolated this far ahead at its filtered
            rate is within `margin_warn_edge_fraction` of an edge, s.
    """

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
    bumpless: bool = True
    torque_limit_nm: tuple[float, ...] = DEFAULT_TORQUE_LIMIT_NM
    integral_limit: float | None = None
    max_dt_s: float = 0.01
    max_clock_step_s: float = 0.1
    max_input_age_s: float = 0.02
    stale_cycles: int = 5
    fall_angle_limit_rad: float = 0.5
    edge_cycles: int = 10
    edge_zero_force_n: float = 0.5
    edge_zero_cycles: int = 10
    edge_zero_window_cycles: int = 500
    edge_zero_window_max: int = 25
    low_force_cycles: int = 50
    plant_damping_nms_per_rad: float = DEFAULT_PLANT_DAMPING_NMS_PER_RAD
    unstable_gains: str = 'refuse'
    control_period_s: float = 0.001
    gravity_model: str = 'model'
    hold_excitation_rad: float = 0.0
    identification_max_relative_ci: float = 0.05
    control_law: str = 'paper'
    cop_margin_m: float = DEFAULT_COP_MARGIN_M
    constrained_damping_ratio: float = DEFAULT_CONSTRAINED_DAMPING_RATIO
    constrained_damping_deadband_radps: float = DEFAULT_CONSTRAINED_DAMPING_DEADBAND_RADPS
    ground_observer: str = 'on'
    push_observer: str = 'on'
    push_cell_bandwidth_radps: float = DEFAULT_CELL_BANDWIDTH_RADPS
    margin_warn_edge_fraction: float = 0.2
    margin_warn_headroom_fraction: float = 0.2
    margin_horizon_s: float = 0.1

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the first bad one."""
        for plane in PLANES:
            law = getattr(self, f'{plane}_law')
            if not isinstance(law, BalanceLaw):
                msg = f'{plane}_law must be a BalanceLaw, got {type(law).__name__}'
                raise ValueError(msg)
            params = getattr(self, f'{plane}_params')
            if not isinstance(params, PlaneParams):
                msg = f'{plane}_params must be a PlaneParams, got {type(params).__name__}'
                raise ValueError(msg)
        s = object.__setattr__
        s(self, 'hold_duration_s', check_non_negative('hold_duration_s', self.hold_duration_s))
        for name in ('hold_kp_nm_per_rad', 'hold_kd_nms_per_rad', 'hip_kp_nm_per_rad',
                     'hip_kd_nms_per_rad', 'edge_zero_force_n', 'plant_damping_nms_per_rad'):
            s(self, name, check_non_negative(name, getattr(self, name)))
        for name in ('max_dt_s', 'max_clock_step_s', 'max_input_age_s', 'fall_angle_limit_rad',
                     'control_period_s'):
            s(self, name, check_positive(name, getattr(self, name)))
        for name in ('stale_cycles', 'edge_cycles', 'edge_zero_cycles', 'low_force_cycles',
                     'edge_zero_window_cycles', 'edge_zero_window_max'):
            check_int_in_range(name, getattr(self, name), 1, 1_000_000)
        for name in ('auto_start', 'bumpless'):
            if not isinstance(getattr(self, name), bool):
                msg = f'{name} must be a bool, got {getattr(self, name)!r}'
                raise ValueError(msg)
        try:
            limits = check_finite_tuple('torque_limit_nm', self.torque_limit_nm,
                                        len(JOINT_NAMES))
        except TypeError:
            msg = (f'torque_limit_nm must be {len(JOINT_NAMES)} numbers (JOINT_NAMES order), '
                   f'got {self.torque_limit_nm!r}')
            raise ValueError(msg) from None
        if min(limits) <= 0.0:
            msg = f'torque_limit_nm must all be > 0, got {limits}'
            raise ValueError(msg)
        if self.max_clock_step_s < self.max_dt_s:
            msg = (f'max_clock_step_s must be >= max_dt_s {self.max_dt_s:g}, got '
                   f'{self.max_clock_step_s:g}')
            raise ValueError(msg)
        for left, right in (('left_ankle_pitch', 'right_ankle_pitch'),
                            ('left_ankle_roll', 'right_ankle_roll')):
            a, b = limits[JOINT_NAMES.index(left)], limits[JOINT_NAMES.index(right)]
            if a != b:
                # The plane torque is split equally: unequal limits would cap the law below
                # what HOLD can command and make the HOLD -> BALANCE switch step.
                msg = (f'torque_limit_nm of {left} and {right} must be equal (the plane '
                       f'torque is split equally), got {a:g} and {b:g}')
                raise ValueError(msg)
        s(self, 'torque_limit_nm', limits)
        if self.integral_limit is not None:
            s(self, 'integral_limit', check_positive('integral_limit', self.integral_limit))
        if self.gravity_model not in GRAVITY_MODELS:
            msg = (f'gravity_model must be one of {", ".join(GRAVITY_MODELS)}, '
                   f'got {self.gravity_model!r}')
            raise ValueError(msg)
        exc = check_non_negative('hold_excitation_rad', self.hold_excitation_rad)
        if exc > 0.1:
            msg = f'hold_excitation_rad must be <= 0.1 rad, got {exc}'
            raise ValueError(msg)
        s(self, 'hold_excitation_rad', exc)
        ci = check_positive('identification_max_relative_ci',
                            self.identification_max_relative_ci)
        if ci > 1.0:
            msg = f'identification_max_relative_ci must be <= 1, got {ci}'
            raise ValueError(msg)
        s(self, 'identification_max_relative_ci', ci)
        if self.unstable_gains not in UNSTABLE_GAIN_POLICIES:
            msg = (f'unstable_gains must be one of {", ".join(UNSTABLE_GAIN_POLICIES)}, '
                   f'got {self.unstable_gains!r}')
            raise ValueError(msg)
        if self.control_law not in CONTROL_LAWS:
            msg = (f'control_law must be one of {", ".join(CONTROL_LAWS)}, got '
                   f'{self.control_law!r}')
            raise ValueError(msg)
        margin = check_non_negative('cop_margin_m', self.cop_margin_m)
        half = min(self.sagittal_params.foot_half_length_m,
                   self.frontal_params.foot_half_length_m)
        if margin >= half:
            msg = (f'cop_margin_m must be below the support half length {half:g} m (the '
                   f'smaller plane\'s), got {margin:g}')
            raise ValueError(msg)
        s(self, 'cop_margin_m', margin)
        s(self, 'constrained_damping_ratio',
          check_in_range('constrained_damping_ratio', self.constrained_damping_ratio, 0.0,
                         MAX_CONSTRAINED_DAMPING_RATIO))
        s(self, 'constrained_damping_deadband_radps',
          check_in_range('constrained_damping_deadband_radps',
                         self.constrained_damping_deadband_radps, 0.0,
                         MAX_CONSTRAINED_DAMPING_DEADBAND_RADPS))
        if self.ground_observer not in GROUND_OBSERVER_MODES:
            msg = (f'ground_observer must be one of {", ".join(GROUND_OBSERVER_MODES)}, got '
                   f'{self.ground_observer!r}')
            raise ValueError(msg)
        if self.push_observer not in PUSH_OBSERVER_MODES:
            msg = (f'push_observer must be one of {", ".join(PUSH_OBSERVER_MODES)}, got '
                   f'{self.push_observer!r}')
            raise ValueError(msg)
        s(self, 'push_cell_bandwidth_radps',
          check_in_range('push_cell_bandwidth_radps', self.push_cell_bandwidth_radps, 0.0,
                         MAX_CELL_BANDWIDTH_RADPS))
        try:
            MarginConfig(self.margin_warn_edge_fraction, self.margin_warn_headroom_fraction,
                         self.margin_horizon_s)
        except ValueError as exc:
            msg = f'margin_{exc}'
            raise ValueError(msg) from None
        for plane in PLANES:
            law = getattr(self, f'{plane}_law')
            reason = self.value_refusal(plane, law)
            if reason is None and self.unstable_gains == 'refuse':
                reason = self.stability_refusal(plane, law)
            if reason is not None:
                msg = f'{plane}_law refused: {reason}'
                raise ValueError(msg)

    def margin_config(self) -> MarginConfig:
        """The stability margin's warning thresholds."""
        return MarginConfig(self.margin_warn_edge_fraction, self.margin_warn_headroom_fraction,
                            self.margin_horizon_s)

    def params(self, plane: str) -> PlaneParams:
        """The model parameters of `plane`."""
        return self.sagittal_params if plane == 'sagittal' else self.frontal_params

    def value_refusal(self, plane: str, law: BalanceLaw) -> str | None:
        """Why `law`'s gains or setpoints are refused on `plane` (`gains.gain_value_refusal`)."""
        return gain_value_refusal(plane, law, self.params(plane),
                                  fall_angle_limit_rad=self.fall_angle_limit_rad)

    def stability_refusal(self, plane: str, law: BalanceLaw) -> str | None:
        """Why `law`'s linearised loop on `plane` is unstable, or too fast for the sampling.

        `gains.stability_refusal` (Routh-Hurwitz), then `gains.sampling_refusal` at
        `control_period_s`.
        """
        params = self.params(plane)
        damping = self.plant_damping_nms_per_rad
        return (stability_refusal(plane, law, params, damping_nms_per_rad=damping)
                or sampling_refusal(plane, law, params, period_s=self.control_period_s,
                                    damping_nms_per_rad=damping))


@dataclass(frozen=True, slots=True)
class SupervisorInputs:
    """One cycle's measurements, plain data (what the bridge and the estimator produce).

    Attributes:
        stamp_s: sample time of the sensor data, s.
        joint_names: names of the joints, the order of position_rad and velocity_radps.
        position_rad: joint angles, rad (the bridge's calibrated encoder angles = the
            paper's ankle angles, REP-103 signs).
        velocity_radps: filtered joint velocities, rad/s.
        cop: the CoP estimate of this sample.
        cell_forces_n: the 8 calibrated cell forces, N, CELL_NAMES order.
        sensors_valid: every sensor frame received and no sensor fault (the bridge's).
        upstream_faults: active upstream faults, e.g. the bridge's, each 'kind: detail'.
    """

    stamp_s: float
    joint_names: tuple[str, ...]
    position_rad: tuple[float, ...]
    velocity_radps: tuple[float, ...]
    cop: CopEstimate
    cell_forces_n: tuple[float, ...]
    sensors_valid: bool
    upstream_faults: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class SupervisorCommand:
    """One cycle's command, plain data.

    Attributes:
        stamp_s: stamp of the inputs it was computed from, s.
        joint_names: the supervisor's joint order.
        effort_nm: torque per joint, N·m (all zero unless HOLD or BALANCE).
        enabled: False: the caller sends zero torque / clears the command.
        state: the state after this update.
        reason: '' or why FAULT / ESTOP (or why INIT is still waiting: 'waiting: ...').
        sagittal_torque_nm: the sagittal plane torque tau (paper sign), N·m.
        frontal_torque_nm: the frontal plane torque tau (paper sign), N·m.
        sagittal_integral: the sagittal law's integral (m·s for law (20), N·s otherwise).
        frontal_integral: the frontal law's integral.
        dt_s: measured time since the previous sample (NaN on the first), s.
        sagittal_theta_rad: the sagittal plane angle theta (mean ankle pitch), rad.
        frontal_theta_rad: the frontal plane angle theta (minus mean ankle roll), rad.
    """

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
    sagittal_theta_rad: float = float('nan')
    frontal_theta_rad: float = float('nan')
