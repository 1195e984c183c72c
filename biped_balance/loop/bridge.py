"""The standalone bridge's 1 kHz cycle in the cycle process (no ROS), and its record.

`BridgeCycle` is the cycle object `biped_balance.loop.process_host` runs in the child of
the `hardware_bridge` executable (distributed mode, docs/processes.md): the bridge core on
its buses (and with `mock: true` the mock robot on a private virtual bus, `Rig`), one
`BridgeCore.cycle` per period. Its ROS face (`biped_balance.nodes.bridge`) keeps
the publishers, the joint_commands subscription and its command guard, the parameters,
the services and /diagnostics, and talks to it through:

- **notifications** (`CycleLink.notify`: never waited for, never answered): `command`
  (stamp_s, names, efforts_nm: a command the guard accepted; the newest of a period is
  stored by `BridgeCore.set_command` at the start of the next period, which checks its
  stamp's age and its count of cycles as for any command), `hold_fault` (the guard's
  commander fault, '' releases it);
- **requests** (answered: None = accepted, else the refusal's reason): `reset`
  (`BridgeCore.reset_faults`), `tare` (`BridgeCore.start_tare`'s refusal),
  `calibrate_scale` ({mass_kg, cop_in_base_m, n_samples, sole_y_m}: one still stance of
  the known-weight calibration, `BridgeCore.start_scale_stance`'s refusal),
  `clear_stances` (the stances kept for the next solve forgotten), `snapshot` (the core's
  diagnostics and its load-cell calibration for /diagnostics, the bus watch and the
  calibration file, as 'snapshot' events);
- **one record per period** (`bridge_fields`): the sample the face publishes as
  joint_states, the two wrenches and load_cells, the flags, the faults, the latched and
  held faults (hardware_bridge/state), the command's age at its D/A write.

A face that dies or hangs sends no more commands: `command_timeout_s` after the last one,
the bridge's `command_stale` fault zeroes the torque (latched), as for a dead controller.
The face's death (its end of the request pipe closed) also stops the cycle at once with
its zero-torque shutdown (`on_face_lost='stop'`): nobody could command, reset or see the
bridge any more.

Never imports rclpy (a test checks it in the child).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from typing import Final, TypedDict

import can

from biped_balance.loop.cycle_link import Records, rclpy_modules, send_snapshot
from biped_balance.loop.cycle_record import cycle_fields
from biped_balance.loop.ipc import Field, RecordLayout
from biped_balance.loop.process_host import ProcessSpec
from biped_balance.loop.process_spec import realtime_settings
from biped_balance.loop.spec import load_bridge
from biped_common.faults import Fault, FaultKind
from hardware_bridge.bridge import (
    BridgeDiagnostics,
    BridgeOutputs,
)
from hardware_bridge.bridge.shutdown import shutdown_cycles
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord
from hardware_bridge.calibration.scale import cell_positions_in_base_m
from hardware_bridge.mock import load_mock_config
from hardware_bridge.nodes.rig import Rig

#: The cycle object the child builds ('module:callable').
BRIDGE_FACTORY: Final = 'biped_balance.loop.bridge:BridgeCycle'
#: The record's pack hook ('module:callable').
BRIDGE_PACK: Final = 'biped_balance.loop.bridge:pack_record'
#: Notifications (unanswered) and requests (answered) the bridge's cycle takes.
BRIDGE_NOTIFICATIONS: Final = ('command', 'hold_fault')
BRIDGE_REQUESTS: Final = ('reset', 'tare', 'calibrate_scale', 'clear_stances', 'snapshot')
#: The sample's fields, as the balance cycle's record names them (`cycle_fields`).
_SAMPLE_FIELDS: Final = ('sample_stamp_s', 'joint_position_rad', 'joint_velocity_radps',
                         'joint_effort_nm', 'left_force_n', 'left_torque_nm', 'right_force_n',
                         'right_torque_nm', 'load_cells_n', 'sensors_valid', 'torque_enabled',
                         'fault_latched', 'fault_count', 'faults')
#: Bytes of the latched and held faults' texts in the record.
FAULT_TEXT_BYTES: Final = 256
#: Cycles the release of a commander fault keeps asking to reset its latch (1 s at 1 kHz).
RELEASE_S: Final = 1.0


class LoadCellsState(TypedDict):
    """The load-cell calibration in use (a snapshot's `load_cells`)."""

    record: LoadCellCalibrationRecord
    revision: int  # counts each new calibration (a tare, a scale solve, a file's)
    status: str  # the last scale calibration's outcome ('' before any)
    stances: int  # stances kept for the next solve
    stance_active: bool  # a stance is collecting samples


class CellCalibration(TypedDict):
    """The cells' gains and offsets in use, per cell (a snapshot's `calibration`)."""

    cell_names: list[str]
    cell_offset_counts: list[float]
    cell_newtons_per_count: list[float]


class BridgeSnapshot(TypedDict):
    """`BridgeCycle.snapshot`: the core's state, plain picklable data."""

    pid: int
    cycles: int
    rclpy_modules: list[str]  # rclpy modules imported in the cycle process (none)
    bridge: BridgeDiagnostics
    out: BridgeOutputs | None  # the last cycle's (None before the first)
    latched_fault: str
    held_fault: str
    release_cycles: int  # cycles left asking to reset a released commander fault
    bus_labels: dict[str, str]
    calibration: CellCalibration
    load_cells: LoadCellsState


def bridge_fields(n_joints: int, n_cells: int) -> tuple[Field, ...]:
    """The bridge cycle's record fields (after the host's)."""
    by_name = {f.name: f for f in cycle_fields(n_joints, n_cells,
                                               fault_text_bytes=FAULT_TEXT_BYTES)}
    return (*(by_name[n] for n in _SAMPLE_FIELDS),
            Field('latched_fault', 'text', FAULT_TEXT_BYTES, '', "the bridge's latched fault "
                  "('' = none; cut to fit): hardware_bridge/state"),
            Field('held_fault', 'text', FAULT_TEXT_BYTES, '', "the commander fault held "
                  "('' = none)"),
            Field('commands_applied', 'i8', 1, '', 'commands stored by set_command so far'),
            Field('command_stamp_s', 'f8', 1, 's', 'stamp of the last command stored '
                  '(NaN: none yet)'),
            Field('sample_to_command_ns', 'i8', 1, 'ns', "D/A write with torque minus its "
                  "command's stamp (the sample's bus read): the loop through the graph; "
                  '0: no torque this period'))


def record_values(out: BridgeOutputs, latched_fault: str = '', held_fault: str = '',
                  commands_applied: int = 0, command_stamp_s: float = math.nan,
                  sample_to_command_ns: int = 0) -> tuple:
    """The values of a bridge record (`bridge_fields` order) of one cycle's outputs."""
    js, lw, rw = out.joint_state, out.left_wrench, out.right_wrench
    return (out.stamp_s, js.position, js.velocity, js.effort, lw.force, lw.torque,
            rw.force, rw.torque, out.load_cells.data, int(out.sensors_valid),
            int(out.torque_enabled), int(bool(latched_fault)), len(out.faults),
            '; '.join(out.faults).encode()[:FAULT_TEXT_BYTES],
            latched_fault.encode()[:FAULT_TEXT_BYTES], held_fault.encode()[:FAULT_TEXT_BYTES],
            commands_applied, command_stamp_s, sample_to_command_ns)


class BridgeCycle:
    """The standalone bridge's cycle in the cycle process: commands in, its record out.

    Args:
        config_file: the bridge parameter file.
        interface: python-can interface override ('' = the file's).
        channel: CAN channel override ('' = the file's).
        command_timeout_s: the command age limit (0 = the file's).
        mock_config_file: host the mock robot on a private virtual bus with this file
            ('' = no mock: real boards, or a mock in another process).
        open_virtual: with a mock, opens a virtual bus (channel, fd) (tests).
        calibration: the load-cell calibration to use instead of the bridge file's gains
            and offsets (the face's `calibration_file`, read there; None = the file's).

    Raises:
        ValueError: `calibration` is of other cells than the bridge's.
    """

    def __init__(self, config_file: str, interface: str = '', channel: str = '',
                 command_timeout_s: float = 0.0, mock_config_file: str = '',
                 open_virtual: Callable[[str, bool], can.BusABC] | None = None,
                 calibration: LoadCellCalibrationRecord | None = None) -> None:
        config = load_bridge(config_file, interface, channel, command_timeout_s)
        mock_config = load_mock_config(mock_config_file) if mock_config_file else None
        self.rig = Rig(config, mock_config, open_virtual=open_virtual)
        self.bridge = self.rig.bridge
        if calibration is not None:
            try:
                self.bridge.set_calibration(calibration)  # (torque off: not refused)
            except ValueError:
                self.rig.close()
                raise
        self.period_s = 1.0 / config.loop_rate_hz
        self.layout = RecordLayout(bridge_fields(len(self.bridge.joint_names),
                                                 len(self.rig.config.cell_names)))
        self.cycles = 0
        self.commands_applied = 0
        self.last: BridgeOutputs | None = None
        self._emit: Callable[[str, str], bool] | None = None
        self._pending: tuple[float, tuple[str, ...], tuple[float, ...]] | None = None
        self._held: str | None = None  # the face's commander fault, for the next period
        self._release_cycles = 0  # cycles left to reset a released commander_fault latch
        self._command_stamp_s = math.nan
        self._s2c_ns = 0
        self._values: tuple = ()
        self.shutdown_done = False

    # -- the host's protocol ------------------------------------------------------------

    def bind_events(self, emit: Callable[[str, str], bool]) -> None:
        """Keep the host's event sender; say hello (pid, whether rclpy is imported here)."""
        self._emit = emit
        emit('hello', json.dumps({'pid': os.getpid(), 'rclpy_imported': 'rclpy' in sys.modules,
                                  'bus_labels': self.rig.bus_labels()}))

    def open(self, now_s: float) -> None:
        """Open the buses (loop thread, before the first cycle)."""
        self.bridge.open(now_s)

    def step(self, now_s: float) -> BridgeCycle:
        """One period: the face's decisions, the boards, the bridge's cycle; self (the record).

        As the one-process node did: the held commander fault, the newest command, then
        (with the mock) the simulated boards before the read, the read stamped after them.
        """
        bridge = self.bridge
        held = self._held
        if held is not None:
            self._held = None
            bridge.hold_fault(held)
            # the commanding node was reset: its reset clears the latch of its fault, once
            # the fault's consequences are gone (its commands are fresh again): asked every
            # cycle for up to RELEASE_S while that fault is the latched one
            self._release_cycles = 0 if held else round(RELEASE_S / self.period_s)
        if self._release_cycles:
            self._release_cycles -= 1
            latched = bridge.latched_fault
            if isinstance(latched, Fault) and latched.kind is FaultKind.COMMANDER_FAULT:
                bridge.reset_faults()
            else:
                self._release_cycles = 0
        cmd = self._pending
        if cmd is not None:
            self._pending = None
            bridge.set_command(*cmd)
            self.commands_applied += 1
            self._command_stamp_s = cmd[0]
        if self.rig.mock is not None:
            # the simulated boards first (hardware's time): the sample is stamped at the read
            self.rig.mock_cycle(now_s)
            now_s = time.monotonic()
            self.rig.mock_catch_up(now_s)  # stalled since: the boards kept sending
        out = bridge.cycle(now_s)
        self._s2c_ns = (max(1, round((time.monotonic() - self._command_stamp_s) * 1e9))
                        if out.torque_enabled and math.isfinite(self._command_stamp_s) else 0)
        self.last = out
        self.cycles += 1
        self._values = self.record_values(out)
        return self

    def request(self, name: str, args: object) -> str | None:
        """A notification or request of the face; None = accepted, else why not."""
        if name == 'command':
            if not (isinstance(args, (tuple, list)) and len(args) == 3):
                return f'command: needs (stamp_s, names, efforts_nm), got {args!r}'
            stamp_s, names, efforts = args
            self._pending = (float(stamp_s), tuple(names), tuple(efforts))
            return None
        if name == 'hold_fault':
            self._held = str(args or '')
            return None
        if name == 'reset':
            self.bridge.reset_faults()
            return None
        if name == 'tare':
            try:
                self.bridge.start_tare()
            except (RuntimeError, ValueError) as exc:
                return str(exc)
            return None
        if name == 'calibrate_scale':
            return self.calibrate_scale(args)
        if name == 'clear_stances':
            self.bridge.clear_stances()
            return None
        if name == 'snapshot':
            return send_snapshot(self._emit, args if isinstance(args, int) else 0,
                                 self.snapshot())
        return f'unknown request {name!r}'

    def calibrate_scale(self, args: object) -> str | None:
        """Start a still stance of the known-weight calibration; None, or the refusal's reason.

        The cells' positions in base_footprint are the bridge file's in their soles, the
        soles at +/-`sole_y_m` (the node's `calibration.sole_y_m`). Refused by the core as a
        tare is (torque on, a cell fault, a cell not sampled yet, a tare running).

        Args:
            args: {mass_kg, cop_in_base_m ((x, y) or None: unknown), n_samples, sole_y_m}.
        """
        if not isinstance(args, Mapping) or 'mass_kg' not in args:
            return ('calibrate_scale: needs {mass_kg, cop_in_base_m, n_samples, sole_y_m}, '
                    f'got {args!r}')
        lc = self.bridge.config.load_cells
        try:
            sole_y_m = float(args.get('sole_y_m', 0.0))
            positions = cell_positions_in_base_m(self.bridge.config.cell_names, lc.x_in_sole_m,
                                                 lc.y_in_sole_m, (0.0, sole_y_m),
                                                 (0.0, -sole_y_m))
            self.bridge.start_scale_stance(float(args['mass_kg']), positions,
                                           args.get('cop_in_base_m'), args.get('n_samples'))
        except (RuntimeError, ValueError, TypeError) as exc:
            return str(exc)
        return None

    def shutdown(self) -> None:
        """The zero-torque shutdown cycles, the buses closed; said on stderr and as an event."""
        try:
            shutdown_cycles(self.bridge, self.period_s)
        finally:
            d = self.bridge.diagnostics()
            self.rig.close()
            self.shutdown_done = True
            print(f'cycle process {os.getpid()}: bridge shutdown sent '
                  f'{d.shutdown_frames_sent} zero-torque frames'
                  + (f' ({d.shutdown_error})' if d.shutdown_error else ''),
                  file=sys.stderr, flush=True)
            if self._emit is not None:
                self._emit('shutdown', json.dumps({
                    'cycles': self.cycles, 'shutdown_frames_sent': d.shutdown_frames_sent,
                    'shutdown_error': d.shutdown_error}))

    # -- the record -----------------------------------------------------------------------

    def record_values(self, out: BridgeOutputs) -> tuple:
        """The record's values of one cycle's outputs, in `bridge_fields` order."""
        return record_values(out, self.bridge.latched_fault, self.bridge.held_fault,
                             self.commands_applied, self._command_stamp_s, self._s2c_ns)

    def pack_into(self, out: Records) -> None:
        """Write this period's record into the slot (after the host's fields)."""
        for name, value in zip(self.layout.by_name, self._values, strict=True):
            out[name] = value

    def snapshot(self) -> BridgeSnapshot:
        """The core's state, plain picklable data (/diagnostics, the bus watch, the calibration)."""
        b = self.bridge
        return {'pid': os.getpid(), 'cycles': self.cycles,
                'rclpy_modules': rclpy_modules(),
                'bridge': b.diagnostics(), 'out': self.last,
                'latched_fault': b.latched_fault,
                'held_fault': b.held_fault,
                'release_cycles': self._release_cycles,
                'bus_labels': self.rig.bus_labels(),
                'calibration': {
                    'cell_names': list(b.config.cell_names),
                    'cell_offset_counts': list(b.offset_counts),
                    'cell_newtons_per_count': list(b.newtons_per_count)},
                'load_cells': {
                    'record': b.calibration_record, 'revision': b.calibration_revision,
                    'status': b.scale_status, 'stances': b.scale_stances,
                    'stance_active': b.scale_stance_active}}


def pack_record(record: BridgeCycle, out: Records) -> None:
    """The host's pack hook: the cycle's record of this period into the slot."""
    record.pack_into(out)


def bridge_process_spec(params: Mapping[str, object], *, n_joints: int, n_cells: int,
                        period_s: float, realtime: Mapping[str, float] | None = None,
                        slots: int = 4096) -> ProcessSpec:
    """The ProcessSpec of the standalone bridge's cycle.

    Args:
        params: `BridgeCycle`'s keyword arguments (config_file, interface, channel,
            command_timeout_s, mock_config_file, calibration).
        n_joints: the bridge's joints.
        n_cells: the bridge's load cells.
        period_s: the layout's period, s.
        realtime: `realtime_priority`, `cpu_latency_us`, `busy_wait_us`, `lock_memory` (the
            parameters).
        slots: records the ring holds.
    """
    return ProcessSpec(
        factory=BRIDGE_FACTORY, kwargs=dict(params), fields=bridge_fields(n_joints, n_cells),
        pack=BRIDGE_PACK, period_s=period_s, slots=slots, on_face_lost='stop',
        name='bridge-cycle', **realtime_settings(realtime))
