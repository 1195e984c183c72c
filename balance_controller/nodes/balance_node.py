"""balance node: BalanceSupervisor between the sensor topics and joint_commands (docs/ros.md)."""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from balance_controller.control_law.constrained import (
    margin_values,
)
from balance_controller.cop_estimator import CopEstimator
from balance_controller.nodes.cop_estimator_node import declare_estimator
from balance_controller.nodes.supervisor_ros import (
    DEFAULT_MARGIN_DECIMATION,
    SUPERVISOR_PARAMETERS,
    SupervisorPublisher,
    bridge_fault,
    declare_margin_decimation,
    declare_supervisor,
    default_frontal_law,
    gain_changes,
    gains_callback,
    margin_message,
    supervisor_status,
    trigger,
)
from balance_controller.supervisor import (
    PLANES,
    BalanceSupervisor,
    SupervisorCommand,
    controller_faults,
)
from balance_controller.supervisor.gains import apply_gains
from balance_controller.supervisor.inputs import supervisor_inputs
from biped_common.config_files import shipped_config
from biped_common.messages import (
    read_float64_multi_array,
    read_joint_state,
    read_json_string,
    read_wrench,
)
from biped_common.model import PlaneParams
from biped_common.nodes.dds import CONTROL_QOS, create_publishers, log_dds_environment, state_qos
from biped_common.nodes.handoff import CoreGate
from biped_common.nodes.health import Diagnostics, log_transition
from biped_common.realtime import freeze_heap

#: The node, and what it re-exports from supervisor_ros (the suite, older callers).
__all__ = [
    'DEFAULT_MARGIN_DECIMATION',
    'SUPERVISOR_PARAMETERS',
    'BalanceNode',
    'SupervisorPublisher',
    'bridge_fault',
    'declare_margin_decimation',
    'declare_supervisor',
    'default_frontal_law',
    'gain_changes',
    'gains_callback',
    'main',
    'margin_message',
    'supervisor_inputs',
    'supervisor_status',
    'trigger',
    'with_default_params_file',
]

class BalanceNode(Node):
    """The supervisor as a node (distributed mode): one update per complete sample.

    A sample is complete when joint_states and both foot wrenches with the same stamp have
    arrived (load_cells, which has no stamp, is the latest received). The CopEstimate the
    supervisor needs (trust flags, edge margin, contact) is computed here from the
    wrenches by the same core as the cop_estimator node, which a PointStamped could not
    carry. The command is published at once, stamped with the sample's stamp.

    Args:
        context: the rclpy context.
        parameter_overrides: parameters instead of the command line.
        plane_params: default model parameters per plane (default PlaneParams()).
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None,
                 plane_params: Mapping[str, PlaneParams] | None = None) -> None:
        super().__init__('balance', context=context, parameter_overrides=parameter_overrides)
        params = plane_params or {p: PlaneParams() for p in PLANES}
        self.supervisor = BalanceSupervisor(declare_supervisor(self, params))
        self.estimator = CopEstimator(declare_estimator(self))
        self.gate = CoreGate()
        self.add_on_set_parameters_callback(gains_callback(lambda changes: self.gate.call(
            lambda: apply_gains(self.supervisor, changes))))
        log_dds_environment(self)
        self.publisher = SupervisorPublisher(self)
        self.margin_decimation = declare_margin_decimation(self)
        self.margin_pub = create_publishers(self, ('balance/margin',))['balance/margin']
        self.diagnostics = Diagnostics(self)
        self._js: Any = None
        self._wrench: dict[str, tuple[float, tuple[float, float, float]]] = {}
        self._cells: tuple[tuple[str, ...], tuple[float, ...]] | None = None
        self._published_transitions = 0
        self.last: SupervisorCommand | None = None
        self.updates = 0
        #: the bridge's latched fault (hardware_bridge/state), an upstream fault while set
        self.bridge_fault = ''
        self._upstream: tuple[str, ...] = ()
        self.create_subscription(String, 'hardware_bridge/state', self._on_bridge_state,
                                 state_qos())
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, CONTROL_QOS)
        self.create_subscription(Float64MultiArray, 'load_cells', self._on_cells, CONTROL_QOS)
        for foot in ('left', 'right'):
            self.create_subscription(WrenchStamped, f'{foot}_foot/wrench',
                                     lambda m, f=foot: self._on_wrench(m, f), CONTROL_QOS)
        sup = lambda: self.supervisor  # noqa: E731
        self.create_service(Trigger, '~/start', trigger(self.gate, lambda: sup().start(),
                                                        'started'))
        self.create_service(Trigger, '~/stop', trigger(
            self.gate, lambda: sup().stop('estop requested (~/stop)', time.monotonic()),
            'stopped: zero torque, latched until ~/reset'))
        self.create_service(Trigger, '~/reset', trigger(self.gate, lambda: sup().reset(),
                                                        'reset: INIT'))
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_joint_states(self, msg: JointState) -> None:
        self._js = read_joint_state(msg)
        self._maybe_update()

    def _on_cells(self, msg: Float64MultiArray) -> None:
        self._cells = read_float64_multi_array(msg)

    def _on_wrench(self, msg: WrenchStamped, foot: str) -> None:
        stamp, _frame, force, torque = read_wrench(msg)
        self._wrench[foot] = (stamp, (force[2], torque[0], torque[1]))
        self._maybe_update()

    def _maybe_update(self) -> None:
        js, left, right = self._js, self._wrench.get('left'), self._wrench.get('right')
        if js is None or left is None or right is None or self._cells is None:
            return
        if not (js.stamp_s == left[0] == right[0]):
            return
        self._js = None
        self._wrench.clear()
        est = self.estimator.update(js.stamp_s, left[1], right[1])
        inputs = supervisor_inputs(js.stamp_s, js.name, js.position, js.velocity, est,
                                   self._cells[0], self._cells[1], True, self._upstream)
        cmd = self.supervisor.update(time.monotonic(), inputs)
        self.last = cmd
        self.updates += 1
        self.publisher.publish_command(cmd)
        if self.updates % self.margin_decimation == 0:
            self.margin_pub.publish(margin_message(self.publisher.types,
                                                   margin_values(*self.supervisor.margin)))
        self.publish_transitions()

    def _on_bridge_state(self, msg: String) -> None:
        try:
            fault = bridge_fault(read_json_string(msg))
        except ValueError:
            return
        if fault != self.bridge_fault:
            self.bridge_fault = fault
            # the cycle's own fault filter (a latched bridge fault always passes it)
            self._upstream = controller_faults((fault,)) if fault else ()
            if fault:
                self.get_logger().error(f'{fault}: the supervisor faults on it at the next '
                                        'sample')
            else:
                self.get_logger().info('the bridge reports no latched fault')

    def publish_transitions(self) -> None:
        """Publish the transitions not published yet."""
        tr = self.supervisor.transitions
        while self._published_transitions < len(tr):
            t, state, reason = tr[self._published_transitions]
            self.publisher.publish_transition(t, state, reason)
            log_transition(self.get_logger(), t, state, reason)
            self._published_transitions += 1

    def _publish_diagnostics(self) -> None:
        self.publish_transitions()
        status = supervisor_status(f'{self.get_fully_qualified_name()}: balance',
                                   self.supervisor, self.last, (('updates', self.updates),))
        self.diagnostics.publish(time.monotonic(), [status])


def with_default_params_file(args: Sequence[str], name: str) -> list[str]:
    """The command line with `--params-file <config>/<name>` when it names no params file.

    The shipped file describes the robot (its model and the paper's gains); a user's own
    --params-file replaces it, `-p` overrides still apply on top.
    """
    args = list(args)
    path = shipped_config(name)
    if '--params-file' in args or path is None:
        return args
    extra = ['--params-file', str(path)]
    if '--ros-args' in args:
        i = args.index('--ros-args') + 1
        return [*args[:i], *extra, *args[i:]]
    return [*args, '--ros-args', *extra]


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `balance` executable (config/balance.yaml unless --params-file)."""
    from biped_common.nodes.executors import run_standalone

    def make(context: Any) -> BalanceNode:
        node = BalanceNode(context=context)
        freeze_heap()
        return node

    return run_standalone(make, with_default_params_file(
        sys.argv if args is None else args, 'balance.yaml'))


if __name__ == '__main__':
    sys.exit(main())
