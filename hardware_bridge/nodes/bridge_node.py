"""The bridge's ROS pieces: its sensor publishers (raw CDR), /diagnostics status, parameters.

Shared by the bridge's two faces: the standalone `hardware_bridge` executable
(`biped_balance.nodes.bridge`, distributed mode: its 1 kHz cycle in a process of its own)
and the composed `balance_suite` (`biped_balance.nodes.suite`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.node import Node

from biped_common.messages import DiagnosticData
from biped_common.messages.cdr import CycleEncoders, stamp_ns_of
from biped_common.nodes.dds import create_publishers
from biped_common.nodes.health import level_of
from biped_common.nodes.parameters import declare
from hardware_bridge.bridge import BridgeConfig, BridgeCore, BridgeOutputs

_STAMP = struct.Struct('<iI')  # CDR: 4-byte encapsulation header, then header.stamp


def raw_stamp_ns(data: bytes) -> int:
    """header.stamp (integer ns) of a serialised message that starts with a std_msgs/Header."""
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


#: Default Python thread switch interval of the bridge's face, µs: the thread publishing a
#: new sample waits up to this long for the GIL while the executor thread (joint_commands
#: callbacks) runs. (Chosen when the cycle ran in this process: Python's 5000 µs default
#: showed as a period error p99 of ~4 ms.)
SWITCH_INTERVAL_US = 500.0

#: The bridge's sensor topics.
BRIDGE_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells')


class BridgePublisher(CycleEncoders):
    """The bridge's publishers: a cycle record -> joint_states, wrenches, load_cells, raw CDR.

    Each message is packed by a precompiled encoder (`CycleEncoders`: the bytes rclpy's own
    serialisation of `joint_state_from(...)` etc. gives, tested) and handed to
    `Publisher.publish(bytes)`: no rclpy message object is built per sample. With
    message objects, a subscriber on /joint_states held the standalone bridge at 611 Hz
    (11,539 overruns in 22 s).

    Args:
        node: the node that owns the publishers.
        joint_names: the bridge's joint order.
        cell_names: the bridge's load cells.
    """

    def __init__(self, node: Node, joint_names: Sequence[str], cell_names: Sequence[str]
                 ) -> None:
        super().__init__(joint_names, cell_names)
        self.pubs = create_publishers(node, BRIDGE_TOPICS)

    def messages(self, rec: np.ndarray) -> tuple[bytes, bytes, bytes, bytes]:
        """The CDR bytes of one record's topics, in `BRIDGE_TOPICS` order."""
        ns = stamp_ns_of(float(rec['sample_stamp_s']))
        return (self.joint_states.encode(ns, rec['joint_position_rad'].tolist(),
                                         rec['joint_velocity_radps'].tolist(),
                                         rec['joint_effort_nm'].tolist()),
                self.left_wrench.encode(ns, rec['left_force_n'].tolist(),
                                        rec['left_torque_nm'].tolist()),
                self.right_wrench.encode(ns, rec['right_force_n'].tolist(),
                                         rec['right_torque_nm'].tolist()),
                self.load_cells.encode(rec['load_cells_n'].tolist()))

    def publish(self, rec: np.ndarray) -> None:
        """Publish one record's sample (every message encoded before the first is sent)."""
        js, lw, rw, cells = self.messages(rec)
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
                          hardware_id=bus_hardware_id(bridge.config), values=tuple(values))


def bus_hardware_id(config: BridgeConfig) -> str:
    """The /diagnostics hardware_id of a bridge: 'can:<interface>/<channel>,...'."""
    return 'can:' + ','.join(f'{b.interface}/{b.channel}' for b in config.layout.buses)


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
