"""hardware_bridge node: BridgeCore on python-can in its own 1 kHz cycle thread."""

from __future__ import annotations

import dataclasses
import json
import struct
import sys
import time
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from biped_common.messages import DiagnosticData, FieldsEncoder, read_joint_state
from biped_common.nodes.dds import (
    CONTROL_QOS,
    LATCHED_QOS,
    create_publishers,
    log_dds_environment,
    state_qos,
)
from biped_common.nodes.handoff import CoreGate, RateGate
from biped_common.nodes.health import BusWatch, Diagnostics, level_of
from biped_common.nodes.parameters import declare, declare_realtime, settable
from biped_common.realtime import DeadlineLoop, freeze_heap, loop_values
from hardware_bridge.bridge import BridgeConfig, BridgeCore, BridgeOutputs, load_bridge_config
from hardware_bridge.bridge.shutdown import shutdown_cycles
from hardware_bridge.mock import load_mock_config
from hardware_bridge.nodes.command_guard import CommandGuard, normalise_node_name
from hardware_bridge.nodes.rig import Rig, with_bus_override

_STAMP = struct.Struct('<iI')  # CDR: 4-byte encapsulation header, then header.stamp


def raw_stamp_ns(data: bytes) -> int:
    """header.stamp (integer ns) of a serialised message that starts with a std_msgs/Header."""
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


#: Default Python thread switch interval of the standalone bridge, µs. A cycle thread waking
#: from its sleep waits up to this long for the GIL while the executor thread (joint_commands
#: callbacks) runs; Python's 5000 µs default showed as a period error p99 of ~4 ms here.
SWITCH_INTERVAL_US = 500.0

#: The bridge's sensor topics.
BRIDGE_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells')


class BridgePublisher:
    """The bridge's publishers: BridgeOutputs -> joint_states, wrenches, load_cells, raw CDR.

    Each message is packed by a precompiled encoder (`FieldsEncoder`: the bytes rclpy's own
    serialisation of `joint_state_from(...)` etc. gives, tested) and handed to
    `Publisher.publish(bytes)`: no rclpy message object is built in the cycle thread. With
    message objects, a subscriber on /joint_states held the standalone bridge at 611 Hz
    (11,539 overruns in 22 s).

    Args:
        node: the node that owns the publishers.
    """

    def __init__(self, node: Node) -> None:
        self.pubs = create_publishers(node, BRIDGE_TOPICS)
        self.encode = FieldsEncoder()

    def messages(self, out: BridgeOutputs) -> tuple[bytes, bytes, bytes, bytes]:
        """The CDR bytes of one cycle's topics, in `BRIDGE_TOPICS` order."""
        e = self.encode
        return (e.joint_state(out.joint_state), e.wrench_stamped(out.left_wrench),
                e.wrench_stamped(out.right_wrench), e.float64_multi_array(out.load_cells))

    def publish(self, out: BridgeOutputs) -> None:
        """Publish one cycle's outputs (every message encoded before the first is sent)."""
        js, lw, rw, cells = self.messages(out)
        p = self.pubs
        p['joint_states'].publish(js)
        p['left_foot/wrench'].publish(lw)
        p['right_foot/wrench'].publish(rw)
        p['load_cells'].publish(cells)


def bridge_status(name: str, bridge: BridgeCore, out: BridgeOutputs | None,
                  extra: Sequence[tuple[str, Any]] = ()) -> DiagnosticData:
    """The /diagnostics status of a bridge core (faults, counters, shutdown)."""
    d = bridge.diagnostics()
    faults = out.faults if out is not None else ()
    warnings = out.warnings if out is not None else ()
    values = [
        ('torque_enabled', out.torque_enabled if out is not None else False),
        ('sensors_valid', out.sensors_valid if out is not None else False),
        ('faults', '; '.join(faults)), ('warnings', '; '.join(warnings)),
        ('latched_fault', d.latched_fault), ('frames_sent', d.frames_sent),
        ('frames_received', sum(d.frames_received.values())),
        ('frames_lost', sum(d.frames_lost.values())), ('bus_errors', d.bus_errors),
        ('last_error', d.last_error), ('command_rejects', d.command_rejects),
        ('dac_ack_lag', d.dac_ack_lag), ('tare_active', d.tare_active),
        ('buses_up', ','.join(f'{k}={v}' for k, v in d.buses_up.items())),
        ('shutdown_frames_sent', d.shutdown_frames_sent),
        ('shutdown_error', d.shutdown_error), *extra]
    message = faults[0] if faults else ('warnings: ' + warnings[0] if warnings else 'ok')
    return DiagnosticData(name=name, level=level_of(faults, warnings), message=message,
                          hardware_id='can:' + ','.join(
                              f'{b.interface}/{b.channel}' for b in bridge.config.layout.buses),
                          values=tuple(values))


def watch_buses(gate: CoreGate, bridge: BridgeCore, watch: BusWatch) -> None:
    """Log the bridge's buses that went down or came back (its state read in its thread)."""
    try:
        d = gate.call(bridge.diagnostics)
    except TimeoutError:  # the cycle thread is not answering: /diagnostics says so
        return
    watch.update(d.buses_up, d.last_error)


def stopped_line(loop: Any, bridge: BridgeCore) -> str:
    """The log line of a stopped cycle: cycles, overruns, the zero-torque frames sent."""
    d = bridge.diagnostics()
    return (f'stopped: {loop.cycles} cycles, {loop.overruns} overruns; shutdown sent '
            f'{d.shutdown_frames_sent} zero-torque frames'
            + (f' ({d.shutdown_error})' if d.shutdown_error else ''))


def declare_bridge(node: Node) -> dict[str, Any]:
    """Declare the bridge's configuration parameters (read-only) and return their values."""
    return {
        'config_file': declare(node, 'config_file', 'hardware_bridge.yaml',
                               'bridge parameter YAML (path or name in config/)',
                               read_only=True),
        'interface': declare(node, 'interface', '', "python-can interface override "
                             "('' = the file's; 'socketcan', 'virtual')", read_only=True),
        'channel': declare(node, 'channel', '', "CAN channel override ('' = the file's; "
                           'comma-separated for several buses)', read_only=True),
    }


def bridge_config(params: dict[str, Any]) -> BridgeConfig:
    """The bridge configuration of `declare_bridge`'s values (file + bus override).

    Raises:
        ConfigError: a bad file; ValueError: a bad override.
    """
    config = load_bridge_config(params['config_file'])
    return dataclasses.replace(config, layout=with_bus_override(
        config.layout, params['interface'], params['channel']))


def reset_faults(gate: CoreGate, bridge: BridgeCore, response: Any) -> Any:
    """Serve ~/reset: ask the bridge to clear its latched fault (applied by the next cycle)."""
    latched = gate.call(lambda: (bridge.latched_fault, bridge.reset_faults())[0])
    response.success = True
    response.message = (f'reset requested: clears {latched!r} if no fault is active in the '
                        'next cycle' if latched else 'no latched fault')
    return response


def tare(gate: CoreGate, bridge: BridgeCore, response: Any) -> Any:
    """Serve ~/tare: start a tare in the cycle thread; the refusal reason on failure."""
    def start() -> str:
        bridge.start_tare()
        return 'tare started'

    try:
        response.message = gate.call(start)
        response.success = True
    except (RuntimeError, ValueError, TimeoutError) as exc:
        response.success = False
        response.message = str(exc)
    return response


class HardwareBridgeNode(Node):
    """The bridge as a node: a cycle thread at the layout's rate runs BridgeCore.cycle.

    Standalone (`hardware_bridge` executable, distributed mode): joint_commands from the
    graph are handed to the cycle thread (the core is only touched there) and applied by
    its next cycle, which publishes its sample at once (`_publish`); with `mock: true` the
    mock robot runs in the same thread on a private virtual bus (python-can `virtual`
    buses exist inside one process only).

    Args:
        context: the rclpy context.
        parameter_overrides: parameters instead of the command line.
        cli_args: ROS arguments (e.g. --params-file).
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None,
                 cli_args: list[str] | None = None) -> None:
        super().__init__('hardware_bridge', context=context,
                         parameter_overrides=parameter_overrides, cli_args=cli_args)
        p = declare_bridge(self)
        self.config_file = p['config_file']
        self.interface = p['interface']
        self.channel = p['channel']
        self.command_publisher = normalise_node_name(declare(
            self, 'command_publisher', '/balance', 'fully qualified name of the one node '
            'allowed to publish joint_commands (any other publisher on the topic refuses '
            'every command; its FAULT / ESTOP on balance/state stops the torque)',
            read_only=True))
        rate_hz = declare(self, 'publish_rate_hz', 1000.0, 'rate of the sensor topics', 'Hz',
                          1.0, 1000.0)
        self.mock_enabled = declare(self, 'mock', False, 'host the mock robot on a private '
                                    'virtual bus in this process', read_only=True)
        self.mock_config_file = declare(self, 'mock_config_file', 'mock_hardware.yaml',
                                        'mock parameter YAML', read_only=True)
        self.realtime = declare_realtime(self)  # the cycle loop's keywords
        self.switch_interval_us = declare(
            self, 'gil_switch_interval_us', SWITCH_INTERVAL_US, "Python's thread switch "
            'interval (sys.setswitchinterval, set by the executable): how long the executor '
            'thread may hold the GIL before the cycle thread gets it', 'µs', 10.0, 5000.0,
            read_only=True)
        timeout = declare(self, 'command_timeout_s', 0.0, "command age limit (0 = the file's "
                          'command_timeout_s); in distributed mode it covers the hop from the '
                          'balance node', 's', 0.0, 1.0, read_only=True)
        log_dds_environment(self)

        config = bridge_config(p)
        if timeout > 0:
            config = dataclasses.replace(config, command_timeout_s=timeout)
        mock_config = load_mock_config(self.mock_config_file) if self.mock_enabled else None
        self.rig = Rig(config, mock_config)
        self.bridge = self.rig.bridge
        self.period_s = 1.0 / config.loop_rate_hz
        self.gate = CoreGate()
        self.publisher = BridgePublisher(self)
        self.diagnostics = Diagnostics(self)
        self._pending_command: tuple[float, tuple[str, ...], tuple[float, ...]] | None = None
        self.commands_received = 0
        self.publish_errors = 0
        self.last_publish_error = ''
        self.commands_blocked = 0
        self._last_out: BridgeOutputs | None = None
        self.rate = RateGate(rate_hz, self.period_s)
        self.add_on_set_parameters_callback(settable(self.rate, {'publish_rate_hz': 'rate_hz'}))
        commands = self.create_subscription(JointState, 'joint_commands', self._on_command,
                                            CONTROL_QOS)
        self.guard = CommandGuard(self, self.command_publisher,
                                  self.resolve_topic_name('joint_commands'), commands)
        self._held_fault: str | None = None  # the guard's fault for the cycle thread
        self._release_cycles = 0  # cycles left to reset a released commander_fault latch
        self.create_subscription(String, 'balance/state', self._on_commander_state,
                                 LATCHED_QOS)
        # the latched fault, for the commanding node's supervisor (distributed mode)
        self._state_pub = self.create_publisher(String, '~/state', state_qos())
        self._state_sent: str | None = None
        self.create_service(Trigger, '~/tare', lambda _req, res: tare(self.gate, self.bridge,
                                                                      res))
        self.create_service(Trigger, '~/reset', lambda _req, res: reset_faults(
            self.gate, self.bridge, res))
        self.create_timer(1.0, self._publish_diagnostics)
        self.bus_watch = BusWatch(self.get_logger(), self.rig.bus_labels())
        self.loop = DeadlineLoop(self._cycle, self.period_s, name='bridge-cycle',
                                 **self.realtime,
                                 before=lambda: self.bridge.open(time.monotonic()),
                                 after=self._shutdown)

    def start(self) -> None:
        """Start the cycle thread."""
        self.gate.attached = True
        self.loop.start()
        watch_buses(self.gate, self.bridge, self.bus_watch)
        self.get_logger().info(
            f'cycle at {1 / self.period_s:.0f} Hz ({self.loop.granted}); buses '
            f'{[self.rig.bus_label(b) for b in self.rig.config.layout.buses]}'
            f'{"; mock robot in-process" if self.rig.mock else ""}')

    def stop(self) -> None:
        """Stop the cycle (zero-torque shutdown cycles); close the buses."""
        self.loop.stop()
        self.gate.attached = False
        self.rig.close()
        self.get_logger().info(stopped_line(self.loop, self.bridge))

    # -- cycle thread ---------------------------------------------------------------------

    def _cycle(self, now_s: float) -> None:
        self.gate.run_pending()
        held = self._held_fault
        if held is not None:
            self._held_fault = None
            self.bridge.hold_fault(held)
            # the commanding node was reset: its reset clears the latch of its fault, once
            # the fault's consequences are gone (its commands are fresh again): asked every
            # cycle for up to 1 s while that fault is the latched one
            self._release_cycles = 0 if held else round(1.0 / self.period_s)
        if self._release_cycles:
            self._release_cycles -= 1
            if self.bridge.latched_fault.startswith('commander_fault'):
                self.bridge.reset_faults()
            else:
                self._release_cycles = 0
        cmd = self._pending_command
        if cmd is not None:
            self._pending_command = None
            self.bridge.set_command(*cmd)
        if self.rig.mock is not None:
            # the simulated boards first (hardware's time): the sample is stamped at the read
            self.rig.mock_cycle(now_s)
            now_s = time.monotonic()
            self.rig.mock_catch_up(now_s)  # stalled since: the boards kept sending
        out = self.bridge.cycle(now_s)
        self._last_out = out
        latched = self.bridge.latched_fault
        if latched != self._state_sent:
            self._publish_state(now_s, latched)
        if self.rate.due(now_s):
            self._publish(out)

    def _publish(self, out: BridgeOutputs) -> None:
        """Publish this cycle's sample at once (in the cycle thread; an error is counted).

        The sensor topics are the loop in distributed mode: a sample is worth most when it
        is new. A FIFO hand-off to a publisher thread (the composed suite's) polled every
        1 ms and, after a stall, worked through its backlog oldest first, so the balance
        node answered samples each older than the last (measured: the command age ramping
        up to the 50 ms timeout). A RELIABLE KEEP_LAST writer never blocks.
        """
        try:
            self.publisher.publish(out)
        except Exception as exc:  # a publish on a context being shut down, a bad value
            self.publish_errors += 1
            self.last_publish_error = f'{type(exc).__name__}: {exc}'

    def _publish_state(self, now_s: float, latched: str) -> None:
        """hardware_bridge/state (latched JSON): the bridge's latched fault, on each change."""
        try:
            self._state_pub.publish(String(data=json.dumps(
                {'t': now_s, 'latched_fault': latched, 'held_fault': self.bridge.held_fault})))
            self._state_sent = latched
        except Exception as exc:  # a publish on a context being shut down
            self.publish_errors += 1
            self.last_publish_error = f'{type(exc).__name__}: {exc}'

    def _shutdown(self) -> None:
        shutdown_cycles(self.bridge, self.period_s)

    # -- executor thread ------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        self.commands_received += 1
        if not self.guard.accept():
            self.commands_blocked = self.guard.refused
            if self.guard.refused in (1, 10, 100, 1000) or self.guard.refused % 10000 == 0:
                self.get_logger().warning(
                    f'refused {self.guard.refused} joint_commands: {self.guard.blocked_reason}')
            return
        # (while the commanding node is in FAULT / ESTOP its commands are still taken: the
        # held commander_fault zeroes the torque, and the command's age stays tracked)
        f = read_joint_state(msg)
        self._pending_command = (f.stamp_s, f.name, f.effort)

    def _on_commander_state(self, msg: String) -> None:
        before = self.guard.commander_fault
        fault = self.guard.on_state(msg.data)
        if fault != before:
            self._held_fault = fault
            if fault:
                self.get_logger().error(f'{fault}: zero torque, latched')
            else:
                self.get_logger().info(f'{self.command_publisher} is {self.guard.commander_state}'
                                       ': its commands are used again')

    @property
    def _blocked_reason(self) -> str:
        return self.guard.blocked_reason

    def _check_command_sources(self) -> None:
        self.guard.vet()

    def _publish_diagnostics(self) -> None:
        self._check_command_sources()
        watch_buses(self.gate, self.bridge, self.bus_watch)
        extra = (*loop_values(self.loop), ('publish_errors', self.publish_errors),
                 ('last_publish_error', self.last_publish_error),
                 ('commands_received', self.commands_received),
                 ('commands_blocked', self.commands_blocked),
                 ('command_source_block', self._blocked_reason),
                 ('command_publisher', self.command_publisher),
                 ('commander_state', self.guard.commander_state),
                 ('commander_fault', self.guard.commander_fault))
        status = bridge_status(f'{self.get_fully_qualified_name()}: bridge', self.bridge,
                               self._last_out, extra)
        self.diagnostics.publish(time.monotonic(), [status])


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `hardware_bridge` executable."""
    from biped_common.nodes.executors import run_standalone

    def make(context: Any) -> HardwareBridgeNode:
        node = HardwareBridgeNode(context=context)
        sys.setswitchinterval(node.switch_interval_us * 1e-6)
        freeze_heap()
        return node

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
