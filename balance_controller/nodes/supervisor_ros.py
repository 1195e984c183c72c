"""The supervisor's ROS pieces the balance node and the composed suite share.

Its parameters (declared and validated, the gains changed at run time), its publisher of
commands and transitions, its diagnostics status, its services and the bridge's latched
fault read from hardware_bridge/state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final

from rclpy.node import Node
from std_msgs.msg import String

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.control_law.constrained import (
    MARGIN_LABELS,
    margin_diagnostics,
)
from balance_controller.control_law.push import MAX_CELL_BANDWIDTH_RADPS
from balance_controller.supervisor import (
    PAPER_PILOT_LAW,
    PLANES,
    BalanceSupervisor,
    SupervisorCommand,
    SupervisorConfig,
    SupervisorState,
)
from balance_controller.supervisor.parameters import (
    GAIN_PARAMETERS,
    MODEL_PARAMETERS,
)
from biped_common.faults import Fault, FaultSource
from biped_common.messages import (
    DIAG_ERROR,
    DIAG_OK,
    DIAG_WARN,
    DiagnosticData,
    float64_multi_array,
    joint_state,
    json_string,
    ros_types,
)
from biped_common.model import PlaneParams
from biped_common.nodes.dds import create_publishers, state_qos
from biped_common.nodes.handoff import CoreGate
from biped_common.nodes.parameters import accept, declare, finite_refusal, refuse

#: Supervisor options (read-only): SupervisorConfig field -> (description, unit, lo, hi).
SUPERVISOR_PARAMETERS: Final[dict[str, tuple[str, str, float | None, float | None]]] = {
    'hold_duration_s': ('time in HOLD before BALANCE', 's', 0.0, 600.0),
    'hold_kp_nm_per_rad': ('ankle PD stiffness in HOLD', 'N·m/rad', 0.0, 1000.0),
    'hold_kd_nms_per_rad': ('ankle PD damping in HOLD', 'N·m·s/rad', 0.0, 100.0),
    'hip_kp_nm_per_rad': ('hip PD stiffness (leg_swing, lateral_sway)', 'N·m/rad', 0.0,
                          1000.0),
    'hip_kd_nms_per_rad': ('hip PD damping', 'N·m·s/rad', 0.0, 100.0),
    'auto_start': ('INIT -> HOLD on the first valid inputs (false: wait for ~/start)', '',
                   None, None),
    'max_input_age_s': ('inputs older than this -> FAULT', 's', 1e-4, 10.0),
    'max_clock_step_s': ('a cycle later than this after the previous one -> FAULT', 's',
                         1e-3, 10.0),
    'fall_angle_limit_rad': ('|ankle angle| beyond this -> FAULT', 'rad', 0.01, 1.5),
    'unstable_gains': ("'refuse' or 'warn' gains whose linearised loop is unstable", '',
                       None, None),
    'gravity_model': ("M g L of the compensation: 'model' (the model parameters') or "
                      "'identified' (estimated in HOLD; needs hold_excitation_rad)", '', None,
                      None),
    'hold_excitation_rad': ('amplitude of the sine on the ankle PD setpoint in HOLD (two '
                            'periods, the second faded to 0; 0 = none)', 'rad', 0.0, 0.1),
    'identification_max_relative_ci': ('an identified M g L is used when its 95 % '
                                       'half-width is at most this fraction', '', 1e-4, 1.0),
    'control_law': ("'paper' (law (20) as configured) or 'constrained' (the torque bounded "
                    'so its CoP stays inside the support polygon shrunk by cop_margin_m)', '',
                    None, None),
    'cop_margin_m': ('the constrained law: margin inside each support edge', 'm', 0.0, 0.5),
    'constrained_damping_ratio': ('the constrained law: each plane\'s K_d at least '
                                  '2 ratio sqrt(K_p I), this damping ratio of the ankle loop '
                                  '(0: the gains\' K_d)', '', 0.0, 10.0),
    'constrained_damping_deadband_radps': ('the constrained law: the added damping acts on '
                                           'the ankle rate beyond this dead band only',
                                           'rad/s', 0.0, 10.0),
    'ground_observer': ("the constrained law: 'off' (its PD on the ankle angle) or 'on' (on "
                        'the body angle in space observed through a sudden slope step, the '
                        'CoP set point on the observed slope)', '', None, None),
    'push_observer': ("the constrained law: 'off' (no feed-forward) or 'on' (the sudden "
                      'external moment on the body, observed from its angle and the applied '
                      'torque, fed forward within the polygon bounds; with ground_observer on)',
                      '', None, None),
    'push_cell_bandwidth_radps': ('the push observer: the rate at which its external moment '
                                  'follows the one the load cells show (the measured CoP '
                                  'moment, the transmitted torque; 0: the body angle alone)',
                                  'rad/s', 0.0, MAX_CELL_BANDWIDTH_RADPS),
    'margin_warn_edge_fraction': ('balance/margin warns when the CoP is within this fraction '
                                  'of the half length of an edge', '', 0.0, 0.99),
    'margin_warn_headroom_fraction': ('balance/margin warns when the torque headroom is '
                                      'below this fraction of the no-tip bound', '', 0.0,
                                      0.99),
    'margin_horizon_s': ('balance/margin also warns when the CoP extrapolated this far ahead '
                         'at its filtered rate is near an edge', 's', 0.0, 1.0),
}


#: The default decimation of balance/margin (every 10th cycle: 100 Hz at 1 kHz).
DEFAULT_MARGIN_DECIMATION: Final[int] = 10


def declare_margin_decimation(node: Node) -> int:
    """Declare `margin_decimation` (balance/margin every N cycles, read-only); its value."""
    return declare(node, 'margin_decimation', DEFAULT_MARGIN_DECIMATION,
                   'balance/margin is published every this-many control cycles', 'cycles',
                   1, 100000, read_only=True)


def margin_message(types: Any, values: Sequence[float]) -> Any:
    """The balance/margin message of a margin's values (MARGIN_LABELS order)."""
    return float64_multi_array(types, MARGIN_LABELS, values)


def default_frontal_law(params: Mapping[str, PlaneParams]) -> BalanceLaw:
    """The frontal law: the paper's pilot gains, the same force-unit K_f (conventions.md)."""
    scale = params['sagittal'].foot_half_length_m / params['frontal'].foot_half_length_m
    return dataclasses.replace(PAPER_PILOT_LAW, kf=PAPER_PILOT_LAW.kf * scale)


def declare_supervisor(node: Node, plane_params: Mapping[str, PlaneParams],
                       laws: Mapping[str, BalanceLaw] | None = None,
                       options: Mapping[str, Any] | None = None) -> SupervisorConfig:
    """Declare the balance parameters on `node`; return the validated SupervisorConfig.

    Args:
        node: the node.
        plane_params: default model parameters per plane (overridden by parameters).
        laws: default law per plane (default: the paper's pilot gains, docs/conventions.md).
        options: defaults of SUPERVISOR_PARAMETERS fields (e.g. hold_duration_s).

    Raises:
        ValueError: the configuration is refused (SupervisorConfig's reason).
    """
    if laws is None:
        laws = {'sagittal': PAPER_PILOT_LAW, 'frontal': default_frontal_law(plane_params)}
    kwargs: dict[str, Any] = {}
    for plane in PLANES:
        base = laws[plane]
        kind = declare(node, f'{plane}.law', str(base.kind.value),
                       "law kind: 'gc-cop' (20), 'gc' (2)/(19)/(22), 'no-gc' (1)",
                       read_only=True)
        gains = {name: declare(node, f'{plane}.{name}', float(getattr(base, name)),
                               f'{plane}: {d}', unit, lo, hi)
                 for name, (d, unit, lo, hi) in GAIN_PARAMETERS.items()}
        kwargs[f'{plane}_law'] = dataclasses.replace(base, kind=LawKind(kind), **gains)
        p = plane_params[plane]
        model = {name: declare(node, f'{plane}.{name}', float(getattr(p, name)),
                               f'{plane}: {d}', unit, lo, hi, read_only=True)
                 for name, (d, unit, lo, hi) in MODEL_PARAMETERS.items()}
        kwargs[f'{plane}_params'] = dataclasses.replace(p, **model)
    base_cfg = SupervisorConfig(**kwargs)
    for name, (d, unit, lo, hi) in SUPERVISOR_PARAMETERS.items():
        default = (options or {}).get(name, getattr(base_cfg, name))
        kwargs[name] = declare(node, name, default, d, unit, lo, hi, read_only=True)
    return SupervisorConfig(**kwargs)


def gain_changes(params: Sequence[Any]) -> dict[str, dict[str, float]]:
    """Plane -> {field: value} of the gain parameters among `params`."""
    out: dict[str, dict[str, float]] = {}
    for p in params:
        plane, _, name = p.name.partition('.')
        if plane in PLANES and name in GAIN_PARAMETERS:
            out.setdefault(plane, {})[name] = float(p.value)
    return out


def gains_callback(apply_changes: Callable[[dict[str, dict[str, float]]], str | None]
                   ) -> Callable[[list], Any]:
    """A parameter callback: refuses non-finite values, else hands the gain changes on.

    Args:
        apply_changes: applies {plane: {gain: value}} to the supervisor wherever it runs (a
            thread of this process through its CoreGate, or the suite's cycle process);
            returns None or the refusal's reason; TimeoutError when it does not answer.
    """
    def callback(params: list) -> Any:
        reason = finite_refusal(params)
        if reason:
            return refuse(reason)
        changes = gain_changes(params)
        if not changes:
            return accept()
        try:
            reason = apply_changes(changes)
        except TimeoutError as exc:
            return refuse(str(exc))
        return refuse(reason) if reason else accept()

    return callback


def bridge_fault(state: Any) -> Fault | str:
    """The fault a hardware_bridge/state JSON reports ('' when none, or not understood).

    The bridge's latched fault, as its latch (`Fault.latched`, text
    `fault_latched: <reason>`); its kind read back from the reason's text.
    """
    if not isinstance(state, dict):
        return ''
    latched = state.get('latched_fault', '')
    if not isinstance(latched, str) or not latched:
        return ''
    return Fault.parse(latched, FaultSource.BRIDGE).as_latched()


class SupervisorPublisher:
    """joint_commands (effort = torque, stamp = its sample) and balance/state (latched JSON).

    Args:
        node: the node that owns the publishers.
    """

    def __init__(self, node: Node) -> None:
        self.types = ros_types()
        self.commands = create_publishers(node, ('joint_commands',))['joint_commands']
        self.state = node.create_publisher(String, 'balance/state', state_qos())

    def publish_command(self, cmd: SupervisorCommand) -> None:
        """Publish one command."""
        self.commands.publish(joint_state(self.types, cmd.stamp_s, cmd.joint_names,
                                          effort=cmd.effort_nm))

    def publish_transition(self, t: float, state: str, reason: str) -> None:
        """Publish one state transition."""
        self.state.publish(json_string(self.types, {'t': t, 'state': state,
                                                    'reason': reason}))


def supervisor_status(name: str, sup: BalanceSupervisor, cmd: SupervisorCommand | None,
                      extra: Sequence[tuple[str, Any]] = ()) -> DiagnosticData:
    """The /diagnostics status of the supervisor (state, reason, gains, torques)."""
    state = sup.state
    level = {SupervisorState.FAULT: DIAG_ERROR, SupervisorState.ESTOP: DIAG_WARN}.get(
        state, DIAG_OK)
    reason = sup.fault_reason or (cmd.reason if cmd is not None else '')
    values: list[tuple[str, Any]] = [('state', state.value), ('fault_reason', sup.fault_reason),
                                     ('reason', cmd.reason if cmd is not None else '')]
    if cmd is not None:
        values += [('sagittal_torque_nm', cmd.sagittal_torque_nm),
                   ('frontal_torque_nm', cmd.frontal_torque_nm),
                   ('sagittal_integral', cmd.sagittal_integral),
                   ('frontal_integral', cmd.frontal_integral), ('dt_s', cmd.dt_s)]
    for plane in PLANES:
        law = sup.laws[plane]
        values += [(f'{plane}.{k}', float(getattr(law, k))) for k in GAIN_PARAMETERS]
    values += [(f'gain_warning.{p}', w) for p, w in sup.gain_warnings.items()]
    margin = getattr(sup, 'margin', None)
    if margin is not None:
        values += margin_diagnostics(margin)
        config = getattr(sup, 'config', None)
        if config is not None:
            values += [('control_law', config.control_law),
                       ('cop_margin_m', config.cop_margin_m),
                       ('constrained_damping_ratio', config.constrained_damping_ratio),
                       ('constrained_damping_deadband_radps',
                        config.constrained_damping_deadband_radps),
                       ('ground_observer', config.ground_observer),
                       ('push_observer', config.push_observer),
                       ('push_cell_bandwidth_radps', config.push_cell_bandwidth_radps)]
            ground = getattr(sup, 'ground', None) or {}
            values += [(f'ground.{plane}.{name}', value) for plane, observer in ground.items()
                       for name, value in (('angle_rad', observer.ground_angle_rad),
                                           ('moving', observer.moving),
                                           ('steps', observer.steps))]
            push = getattr(sup, 'push', None) or {}
            values += [(f'push.{plane}.{name}', value) for plane, observer in push.items()
                       for name, value in (('moment_nm', observer.moment_nm),
                                           ('cell_moment_nm', observer.cell_moment_nm),
                                           ('feedforward_nm', observer.feedforward_nm))]
    message = f'{state.value}' + (f': {reason}' if reason else '')
    return DiagnosticData(name=name, level=level, message=message, values=(*values, *extra))


def trigger(gate: CoreGate, fn: Callable[[], str | None], ok: str) -> Callable:
    """A std_srvs/Trigger callback running `fn` in the core's thread (None = success)."""
    def callback(_request: Any, response: Any) -> Any:
        try:
            reason = gate.call(fn)
        except TimeoutError as exc:
            reason = str(exc)
        response.success = reason is None
        response.message = ok if reason is None else reason
        return response

    return callback
