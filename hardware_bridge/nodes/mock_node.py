"""mock_hardware node: the simulated robot on a CAN bus (SocketCAN) and its truth topics."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import can
from rclpy.node import Node

from biped_common.messages import (
    BASE_FRAME,
    DiagnosticData,
    joint_state,
    point_stamped,
    ros_types,
    vector3_stamped,
)
from biped_common.nodes.dds import create_publishers, log_dds_environment
from biped_common.nodes.handoff import Drainer, HandOff, RateGate
from biped_common.nodes.health import Diagnostics, level_of
from biped_common.nodes.parameters import declare, settable
from biped_common.realtime import DeadlineLoop, loop_values
from hardware_bridge.mock import GroundTruth, MockConfig, MockHardware, load_mock_config
from hardware_bridge.nodes.rig import with_bus_override

#: The mock's truth topics.
TRUTH_TOPICS = ('mock/truth/joint_states', 'mock/truth/cop', 'mock/truth/ground',
                'mock/truth/push')


class TruthPublisher:
    """mock/truth/joint_states, mock/truth/cop, mock/truth/ground, mock/truth/push.

    Args:
        node: the node that owns the publishers.
    """

    def __init__(self, node: Node) -> None:
        self.types = ros_types()
        pubs = create_publishers(node, TRUTH_TOPICS)
        self.joints, self.cop, self.ground, self.push = (pubs[n] for n in TRUTH_TOPICS)

    def publish(self, stamp_s: float, truth: GroundTruth) -> None:
        """Publish one truth sample stamped `stamp_s` (the cycle's sample time)."""
        t = self.types
        names = tuple(truth.joint_angle_rad)
        self.joints.publish(joint_state(
            t, stamp_s, names, [truth.joint_angle_rad[n] for n in names],
            [truth.joint_velocity_radps[n] for n in names],
            [truth.joint_torque_nm[n] for n in names]))
        cx, cy = truth.cop_in_base_m if truth.cop_in_base_m is not None else (math.nan,) * 2
        self.cop.publish(point_stamped(t, stamp_s, BASE_FRAME, cx, cy))
        self.ground.publish(vector3_stamped(t, stamp_s, BASE_FRAME, truth.ground_roll_rad,
                                            truth.ground_pitch_rad))
        self.push.publish(vector3_stamped(t, stamp_s, BASE_FRAME, *truth.push_n))


def mock_status(name: str, mock: MockHardware, extra: Sequence[tuple[str, Any]] = ()
                ) -> DiagnosticData:
    """The /diagnostics status of the mock."""
    stats = dataclasses.asdict(mock.stats) if dataclasses.is_dataclass(mock.stats) else {}
    faults = [f'{f.kind}:{f.target}@{f.start_s}s' for f in mock.config.faults]
    values = (('mock_time_s', mock.time_s), ('injected_faults', ','.join(faults)),
              *((k, v) for k, v in stats.items()), *extra)
    return DiagnosticData(name=name, level=level_of((), ()), message='simulating',
                          hardware_id='mock', values=values)


class MockHardwareNode(Node):
    """The mock robot on real CAN (SocketCAN, e.g. vcan0) in its own process.

    With python-can's `virtual` interface a bus exists only inside one process: host the
    mock in the bridge's process instead (`hardware_bridge` with `mock: true`, or
    `balance_suite`).

    Args:
        context: the rclpy context.
        parameter_overrides: parameters instead of the command line.
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None
                 ) -> None:
        super().__init__('mock_hardware', context=context,
                         parameter_overrides=parameter_overrides)
        self.config_file = declare(self, 'config_file', 'mock_hardware.yaml',
                                   'mock parameter YAML (path or name in config/)',
                                   read_only=True)
        self.interface = declare(self, 'interface', 'socketcan', "python-can interface "
                                 "('socketcan'; 'virtual' only for a test in this process)",
                                 read_only=True)
        self.channel = declare(self, 'channel', 'vcan0', 'CAN channel(s), comma-separated '
                               'per bus', read_only=True)
        rate_hz = declare(self, 'publish_rate_hz', 1000.0, 'rate of the mock/truth topics',
                          'Hz', 1.0, 1000.0)
        log_dds_environment(self)
        config = load_mock_config(self.config_file)
        self.config: MockConfig = dataclasses.replace(config, layout=with_bus_override(
            config.layout, self.interface, self.channel))
        self.buses = [can.Bus(**b.bus_kwargs()) for b in self.config.layout.buses]
        self.mock = MockHardware(self.config, buses=self.buses)
        self.period_s = 1.0 / self.config.layout.loop_rate_hz
        self.truth = TruthPublisher(self)
        self.diagnostics = Diagnostics(self)
        self.handoff = HandOff(256)
        self.drainer = Drainer(self.handoff, lambda item: self.truth.publish(*item),
                               name='mock-publish')
        self._origin: float | None = None
        self.rate = RateGate(rate_hz, self.period_s)
        self.add_on_set_parameters_callback(settable(self.rate, {'publish_rate_hz': 'rate_hz'}))
        self.loop = DeadlineLoop(self._cycle, self.period_s, name='mock-cycle')
        self.create_timer(1.0, self._publish_diagnostics)

    def start(self) -> None:
        """Start the cycle and publisher threads."""
        self.drainer.start()
        self.loop.start()
        self.get_logger().info(f'mock robot on {[b.channel_info for b in self.buses]}')

    def stop(self) -> None:
        """Stop the threads and close the buses."""
        self.loop.stop()
        self.drainer.stop()
        for b in self.buses:
            b.shutdown()

    def _cycle(self, now_s: float) -> None:
        if self._origin is None:
            self._origin = now_s
        self.mock.cycle(now_s - self._origin)
        if self.rate.due(now_s):
            self.handoff.put((now_s, self.mock.truth()))

    def _publish_diagnostics(self) -> None:
        extra = (*loop_values(self.loop), ('handoff_dropped', self.handoff.dropped))
        self.diagnostics.publish(time.monotonic(), [
            mock_status(f'{self.get_fully_qualified_name()}: mock', self.mock, extra)])


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `mock_hardware` executable."""
    from biped_common.nodes.executors import run_standalone

    return run_standalone(MockHardwareNode, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
