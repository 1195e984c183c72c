"""cop_estimator node: the feet's wrenches in, cop / left_foot/cop / right_foot/cop out."""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node

from balance_controller.cop_estimator import CopEstimate, CopEstimator, CopEstimatorConfig
from biped_common.messages import (
    DIAG_OK,
    DIAG_WARN,
    DiagnosticData,
    cop_points,
    read_wrench,
    ros_types,
)
from biped_common.nodes.dds import CONTROL_QOS, create_publishers, log_dds_environment
from biped_common.nodes.health import Diagnostics
from biped_common.nodes.parameters import accept, declare, finite_refusal, refuse
from biped_common.realtime import freeze_heap

#: Parameters of the estimator: name -> (CopEstimatorConfig field, description, unit).
ESTIMATOR_PARAMETERS = {
    'left_sole_in_base_m': ('left sole centre (x, y) in base_footprint', 'm'),
    'right_sole_in_base_m': ('right sole centre (x, y) in base_footprint', 'm'),
    'min_foot_force_n': ('a foot is in contact from this Fz', 'N'),
    'min_total_force_n': ('the whole CoP is trusted from this total Fz', 'N'),
    'edge_warning_m': ('at_edge when the CoP margin to the support edge is at most this',
                       'm'),
}


#: The estimator's topics, in cop_points order.
COP_TOPICS = ('cop', 'left_foot/cop', 'right_foot/cop')


class CopPublisher:
    """cop, left_foot/cop, right_foot/cop from CopEstimate.

    Args:
        node: the node that owns the publishers.
    """

    def __init__(self, node: Node) -> None:
        self.types = ros_types()
        self.pubs = list(create_publishers(node, COP_TOPICS).values())

    def publish(self, estimate: CopEstimate) -> None:
        """Publish one estimate (untrusted values are NaN)."""
        for pub, msg in zip(self.pubs, cop_points(self.types, estimate), strict=True):
            pub.publish(msg)


def declare_estimator(node: Node, base: CopEstimatorConfig | None = None
                      ) -> CopEstimatorConfig:
    """Declare the estimator parameters on `node` and return the validated config.

    Args:
        node: the node.
        base: the defaults (and the cell positions, which are not parameters).

    Raises:
        ValueError: a bad value (CopEstimatorConfig's reason).
    """
    base = CopEstimatorConfig() if base is None else base
    values = {}
    for name, (description, unit) in ESTIMATOR_PARAMETERS.items():
        default = getattr(base, name)
        default = [float(v) for v in default] if isinstance(default, tuple) else float(default)
        lo, hi = (None, None) if isinstance(default, list) else (0.0, 1000.0)
        v = declare(node, name, default, description, unit, lo, hi)
        values[name] = tuple(v) if isinstance(v, (list, tuple)) else v
    return dataclasses.replace(base, **values)


def estimator_refusal(config: CopEstimatorConfig, params: Sequence[Any]
                      ) -> tuple[str | None, CopEstimatorConfig]:
    """(why refused or None, the new config) for a parameter change of the estimator."""
    reason = finite_refusal(params)
    if reason:
        return reason, config
    changes = {p.name: (tuple(p.value) if isinstance(p.value, (list, tuple)) else p.value)
               for p in params if p.name in ESTIMATOR_PARAMETERS}
    if not changes:
        return None, config
    try:
        return None, dataclasses.replace(config, **changes)
    except (TypeError, ValueError) as exc:
        return str(exc), config


def estimate_status(name: str, estimate: CopEstimate | None,
                    extra: Sequence[tuple[str, Any]] = ()) -> DiagnosticData:
    """The /diagnostics status of the estimator's last estimate."""
    if estimate is None:
        return DiagnosticData(name, DIAG_WARN, 'no wrench received yet', values=tuple(extra))
    values = (('valid', estimate.valid), ('reason', estimate.reason),
              ('cop_x_in_base_m', estimate.cop_x_in_base_m),
              ('cop_y_in_base_m', estimate.cop_y_in_base_m), ('margin_m', estimate.margin_m),
              ('at_edge', estimate.at_edge), ('support', estimate.support),
              ('total_force_z_n', estimate.total_force_z_n), *extra)
    level = DIAG_OK if estimate.valid and not estimate.at_edge else DIAG_WARN
    return DiagnosticData(name, level, 'ok' if estimate.valid else estimate.reason,
                          values=values)


class CopEstimatorNode(Node):
    """The estimator as a node (distributed mode): one estimate per pair of same-stamp wrenches.

    Args:
        context: the rclpy context.
        parameter_overrides: parameters instead of the command line.
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None
                 ) -> None:
        super().__init__('cop_estimator', context=context,
                         parameter_overrides=parameter_overrides)
        self.estimator = CopEstimator(declare_estimator(self))
        self.add_on_set_parameters_callback(self._on_parameters)
        log_dds_environment(self)
        self.publisher = CopPublisher(self)
        self.diagnostics = Diagnostics(self)
        self._left: tuple[float, tuple[float, float, float]] | None = None
        self._right: tuple[float, tuple[float, float, float]] | None = None
        self.last: CopEstimate | None = None
        self.estimates = 0
        self.unpaired = 0
        self.create_subscription(WrenchStamped, 'left_foot/wrench',
                                 lambda m: self._on_wrench(m, 'left'), CONTROL_QOS)
        self.create_subscription(WrenchStamped, 'right_foot/wrench',
                                 lambda m: self._on_wrench(m, 'right'), CONTROL_QOS)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_wrench(self, msg: WrenchStamped, foot: str) -> None:
        stamp, _frame, force, torque = read_wrench(msg)
        sample = (stamp, (force[2], torque[0], torque[1]))
        if foot == 'left':
            self._left = sample
        else:
            self._right = sample
        left, right = self._left, self._right
        if left is None or right is None:
            return
        if left[0] != right[0]:
            self.unpaired += 1
            return
        self._left = self._right = None
        self.last = self.estimator.update(left[0], left[1], right[1])
        self.estimates += 1
        self.publisher.publish(self.last)

    def _on_parameters(self, params: list) -> Any:
        reason, config = estimator_refusal(self.estimator.config, params)
        if reason:
            return refuse(reason)
        if config is not self.estimator.config:
            self.estimator = CopEstimator(config)
        return accept()

    def _publish_diagnostics(self) -> None:
        status = estimate_status(f'{self.get_fully_qualified_name()}: cop', self.last,
                                 (('estimates', self.estimates),
                                  ('unpaired_wrenches', self.unpaired)))
        self.diagnostics.publish(time.monotonic(), [status])


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `cop_estimator` executable."""
    from biped_common.nodes.executors import run_standalone

    def make(context: Any) -> CopEstimatorNode:
        node = CopEstimatorNode(context=context)
        freeze_heap()
        return node

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
