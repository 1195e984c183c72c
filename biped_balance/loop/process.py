"""The suite's ControlCycle in the cycle process (no ROS), and what its ROS face reads back.

`SuiteCycle` is the cycle object `biped_balance.loop.process_host` runs in the child: it
builds the robot's `ControlCycle` from the suite's `CycleSpec` (`build_cycle`, the bus
read stamped by the clock), steps it, packs each period into the record the face
publishes every 1 kHz topic and the bag from (`cycle_fields`, plus the mock's true CoP),
answers the face's requests with the cycle's own answers (None = accepted, else the
refusal's reason), emits the supervisor's transitions as events (never lost: one the
event pipe refuses is sent again the next period) and runs the bridge's zero-torque
shutdown cycles as `shutdown()`.

Requests (`SUITE_REQUESTS`): start, stop, reset, reset_bridge, tare, set_gains
({plane: {gain: value}}, both planes or none), set_estimator_config (a
CopEstimatorConfig), calibrate_scale ({mass_kg, cop_in_base_m, n_samples}: one stance of
the known-weight calibration), clear_stances, snapshot (the cores' state for /diagnostics,
run_info and the bus watch, sent as 'snapshot' events: see `SnapshotAssembler`).

The face's side, also ROS-free: `suite_process_spec` (the `ProcessSpec` of a suite);
`CycleLink` (the child's handle shared by the face's threads) and `RecordWindow` (the
cycle's timing figures of a /diagnostics window) are `biped_balance.loop.cycle_link`'s,
shared with the standalone bridge's face, and re-exported here.

Never imports rclpy (a test checks it in the child).
"""

from __future__ import annotations

import collections
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Final

import can
import numpy as np
import numpy.typing as npt

from balance_controller.control_law.constrained import margin_values
from balance_controller.cop_estimator import CopEstimatorConfig
from balance_controller.supervisor.gains import apply_gains
from biped_balance.loop.cycle import CycleRecord
from biped_balance.loop.cycle_link import (  # noqa: F401  (re-exported)
    CycleLink,
    RecordWindow,
    SnapshotAssembler,
    rclpy_modules,
    send_snapshot,
)
from biped_balance.loop.cycle_record import SUPERVISOR_STATES, cycle_fields
from biped_balance.loop.ipc import Field, RecordLayout
from biped_balance.loop.process_host import ProcessSpec
from biped_balance.loop.process_spec import realtime_settings
from biped_balance.loop.spec import CycleSpec, build_cycle, load_bridge
from hardware_bridge.bridge.shutdown import shutdown_cycles
from hardware_bridge.codec.frames import FrameCodec

#: Records of the shared ring (one numpy structured row per period, `RecordLayout`).
Records = npt.NDArray[np.void]
#: The timing columns of a window (ns).
Columns = npt.NDArray[np.int64]

#: The cycle object the child builds ('module:callable').
SUITE_FACTORY: Final = 'biped_balance.loop.process:SuiteCycle'
#: The record's pack hook ('module:callable').
SUITE_PACK: Final = 'biped_balance.loop.process:pack_record'
#: Requests the suite's cycle answers.
SUITE_REQUESTS: Final = ('start', 'stop', 'reset', 'reset_bridge', 'tare', 'set_gains',
                         'set_estimator_config', 'calibrate_scale', 'clear_stances',
                         'snapshot')
#: Record fields after `cycle_fields` with the mock.
TRUTH_COP_FIELD: Final = Field('truth_cop_m', 'f8', 2, 'm', 'mock/truth/cop x, y (base frame; '
                               'NaN: no load)')
#: The e-stop reason of the ~/stop service.
STOP_REASON: Final = 'estop requested (~/stop)'
_STATE_INDEX = {s: i for i, s in enumerate(SUPERVISOR_STATES)}


def suite_fields(n_joints: int, n_cells: int, truth: bool) -> tuple[Field, ...]:
    """The suite cycle's record fields (`cycle_fields`, and with the mock its true CoP)."""
    fields = cycle_fields(n_joints, n_cells, truth=truth)
    return (*fields, TRUTH_COP_FIELD) if truth else fields


class FrameSniffer:
    """A third bus on each virtual channel of a rig, like candump: the last frames on it.

    Args:
        channels: the python-can virtual channels.
        codec: decodes the frames (its own counters).
        code_signals: the D/A code signals (a frame with one non-zero commands torque).
        keep: frames kept.
    """

    def __init__(self, channels: Sequence[str], codec: FrameCodec, code_signals: Sequence[str],
                 keep: int = 64) -> None:
        self.buses = [can.Bus(interface='virtual', channel=c, fd=True) for c in channels]
        self.frames: collections.deque[can.Message] = collections.deque(maxlen=keep)
        self.codec = codec
        self.code_signals = frozenset(code_signals)
        self.torque_frames = 0  # D/A command frames with a non-zero code seen

    def drain(self) -> None:
        """Move what the buses received into `frames` (the latest kept)."""
        for b in self.buses:
            while (m := b.recv(timeout=0.0)) is not None:
                self.frames.append(m)
                d = self.codec.decode(m)
                if d is not None and any(d.signals.get(k) for k in self.code_signals):
                    self.torque_frames += 1

    def write(self, path: str | Path) -> None:
        """The frames kept and the torque frames seen, as JSON."""
        rows = []
        for m in self.frames:
            decoded = self.codec.decode(m)
            name, signals = ((decoded.name, dict(decoded.signals)) if decoded is not None
                             else ('?', {}))
            rows.append({'t': m.timestamp, 'id': m.arbitration_id, 'name': name,
                         'data': m.data.hex(), 'signals': signals})
        Path(path).write_text(json.dumps(
            {'frames': rows, 'torque_frames_seen': self.torque_frames}, indent=1))

    def close(self) -> None:
        """Shut the buses down."""
        for b in self.buses:
            b.shutdown()


class SuiteCycle:
    """The suite's cycle in the cycle process: ControlCycle, record, requests, events.

    Args:
        spec: the suite's cycle (`suite_spec` of its parameters).
        bus_log: with the mock, a JSON file the last frames seen on the virtual bus are
            written to after the shutdown ('' = none; a test aid, like candump).
        clock: the bus read's stamp after the simulated boards (default time.monotonic).
    """

    def __init__(self, spec: CycleSpec, bus_log: str = '',
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.spec = spec
        self.cycle, self.rig = build_cycle(spec, clock=clock)
        self.cycle.after_write = self._written
        self.period_s = self.cycle.period_s
        self.truth = self.rig.mock is not None
        self.layout = RecordLayout(suite_fields(len(self.rig.bridge.joint_names),
                                                len(self.rig.config.cell_names), self.truth))
        mock = self.rig.mock
        self._cell_positions = (tuple(mock.physics.cell_positions_m)
                                if mock is not None else ())
        self._emit: Callable[[str, str], bool] | None = None
        self._sent_transitions = 0
        self._s2c_ns = 0
        self._values: tuple = ()
        self.bus_log = bus_log
        self.sniffer: FrameSniffer | None = None
        if bus_log and self.truth:
            layout = self.rig.config.layout
            self.sniffer = FrameSniffer([self.rig.channel_of(b) for b in layout.buses],
                                        FrameCodec(layout.codec.database,
                                                   layout.codec.message_names),
                                        self.rig.config.dac_signals)
        self.shutdown_done = False

    # -- the host's protocol ------------------------------------------------------------

    def bind_events(self, emit: Callable[[str, str], bool]) -> None:
        """Keep the host's event sender; say hello (pid, whether rclpy is imported here)."""
        self._emit = emit
        emit('hello', json.dumps({'pid': os.getpid(), 'rclpy_imported': 'rclpy' in sys.modules,
                                  'bus_labels': [self.rig.bus_label(b)
                                                 for b in self.rig.config.layout.buses]}))

    def open(self, now_s: float) -> None:
        """Open the buses (loop thread, before the first cycle)."""
        self.cycle.open(now_s)

    def step(self, now_s: float) -> SuiteCycle:
        """One period of the cycle; self (its record is packed by `pack_record`)."""
        self.cycle.step(now_s)  # -> _written after its D/A write
        if self.sniffer is not None:  # (in this thread: a second one would hold the GIL)
            self.sniffer.drain()
        emit = self._emit
        tr = self.cycle.supervisor.transitions
        while self._sent_transitions < len(tr) and emit is not None:
            t, state, reason = tr[self._sent_transitions]
            if not emit('transition', json.dumps({'t': t, 'state': str(state),
                                                   'reason': reason})):
                break  # the pipe is full: sent again next period
            self._sent_transitions += 1
        return self

    def request(self, name: str, args: object) -> str | None:
        """A request of the face (`SUITE_REQUESTS`); None = accepted, else why not."""
        c = self.cycle
        if name == 'start':
            return c.start()
        if name == 'stop':
            c.stop(str(args) if args else STOP_REASON, time.monotonic())
            return None
        if name == 'reset':
            return c.reset()
        if name == 'reset_bridge':
            c.reset_bridge()
            return None
        if name == 'tare':
            return c.tare()
        if name == 'set_gains':
            if not isinstance(args, Mapping):
                return f'set_gains: expected plane -> gains, got {type(args).__name__}'
            return apply_gains(c.supervisor, args)
        if name == 'set_estimator_config':
            if not isinstance(args, CopEstimatorConfig):
                return f'set_estimator_config: needs a CopEstimatorConfig, got {type(args)}'
            return c.set_estimator_config(args)
        if name == 'calibrate_scale':
            if not isinstance(args, dict) or 'mass_kg' not in args:
                return f'calibrate_scale: needs {{mass_kg, cop_in_base_m, n_samples}}, got {args!r}'
            return c.calibrate_scale(args['mass_kg'], args.get('cop_in_base_m'),
                                     args.get('n_samples'))
        if name == 'clear_stances':
            c.bridge.clear_stances()
            return None
        if name == 'snapshot':
            return self._send_snapshot(args if isinstance(args, int) else 0)
        return f'unknown request {name!r}'

    def shutdown(self) -> None:
        """The zero-torque shutdown cycles, the buses closed, the bus log; a 'shutdown' event."""
        try:
            shutdown_cycles(self.cycle.bridge, self.period_s)
        finally:
            d = self.cycle.bridge.diagnostics()
            self.cycle.close()
            self.shutdown_done = True
            if self.sniffer is not None:
                self.sniffer.drain()
                self.sniffer.write(self.bus_log)
                self.sniffer.close()
            if self._emit is not None:
                self._emit('shutdown', json.dumps({
                    'cycles': self.cycle.cycles, 'shutdown_frames_sent': d.shutdown_frames_sent,
                    'shutdown_error': d.shutdown_error}))

    # -- the record -----------------------------------------------------------------------

    def _written(self, rec: CycleRecord) -> None:
        """Right after the D/A write: sample-to-command, and the record's values."""
        self._s2c_ns = round((time.monotonic() - rec.read_s) * 1e9)
        self._values = self._record_values(rec)

    def _record_values(self, rec: CycleRecord) -> tuple:
        out, est, cmd = rec.out, rec.est, rec.cmd
        js = out.joint_state
        lw, rw = out.left_wrench, out.right_wrench
        nan = math.nan
        cop = ((est.cop_x_in_base_m, est.cop_y_in_base_m, 0.0) if est.valid
               else (nan, nan, 0.0))
        lx, ly = est.left_cop_in_sole_m if est.left_valid else (nan, nan)
        rx, ry = est.right_cop_in_sole_m if est.right_valid else (nan, nan)
        bridge = self.cycle.bridge
        values = (out.stamp_s, js.position, js.velocity, js.effort, lw.force, lw.torque,
                  rw.force, rw.torque, out.load_cells.data, int(out.sensors_valid),
                  int(out.torque_enabled), int(bool(bridge.latched_fault)), len(out.faults),
                  '; '.join(out.faults).encode()[:256], cop, (lx, ly, 0.0), (rx, ry, 0.0),
                  cmd.stamp_s, cmd.effort_nm, int(cmd.enabled),
                  _STATE_INDEX.get(str(cmd.state), -1),
                  len(self.cycle.supervisor.transitions), self._s2c_ns,
                  margin_values(*self.cycle.supervisor.margin))
        mock = self.rig.mock
        if mock is None:  # no truth fields without the mock
            return values
        ph, sc, t = mock.physics, mock.scenario, mock.time_s
        forces = tuple(ph.cell_forces_n)
        total = sum(forces)
        pos = self._cell_positions
        truth_cop = ((sum(f * p[0] for f, p in zip(forces, pos, strict=True)) / total,
                      sum(f * p[1] for f, p in zip(forces, pos, strict=True)) / total)
                     if total > 1e-6 else (nan, nan))
        return (*values, ph.joint_angles_rad(), ph.joint_velocities_radps(), forces,
                (sc.ground_roll(t), sc.ground_pitch(t)), (sc.push_x(t), sc.push_y(t),
                                                          sc.push_z(t)), truth_cop)

    def pack_into(self, out: Records) -> None:
        """Write this period's record into the slot (after the host's fields)."""
        for name, value in zip(self.layout.by_name, self._values, strict=True):
            out[name] = value

    # -- snapshot -----------------------------------------------------------------------

    def snapshot(self) -> dict[str, object]:
        """The cores' state, plain picklable data (what /diagnostics and run_info show)."""
        c = self.cycle
        sup = c.supervisor
        last = c.last
        mock = self.rig.mock
        cfg = self.rig.config
        return {
            'pid': os.getpid(), 'cycles': c.cycles,
            'rclpy_modules': rclpy_modules(),
            'bridge': c.bridge.diagnostics(), 'latched_fault': c.bridge.latched_fault,
            'out': last.out if last is not None else None,
            'est': last.est if last is not None else None,
            'cmd': last.cmd if last is not None else None,
            'supervisor': {'state': sup.state, 'fault_reason': sup.fault_reason,
                           'laws': dict(sup.laws), 'gain_warnings': dict(sup.gain_warnings),
                           'config': sup.config, 'transitions': len(sup.transitions),
                           'identification': {p: e.as_dict()
                                              for p, e in sup.identification.items()},
                           'identified_gravity_moment_nm': dict(
                               sup.identified_gravity_moment_nm),
                           'margin': sup.margin},
            'estimator_config': c.estimator.config,
            'mock': None if mock is None else {
                'time_s': mock.time_s, 'stats': mock.stats,
                'faults': tuple(mock.config.faults)},
            'bus_labels': self.rig.bus_labels(),
            'command_timeout_s': cfg.command_timeout_s,
            'calibration': {
                'joint_names': list(cfg.joint_names),
                'encoder_zero_offset_rad': [e.zero_offset_rad for e in cfg.encoders],
                'cell_names': list(cfg.cell_names),
                'cell_offset_counts': list(c.bridge.offset_counts),
                'cell_newtons_per_count': list(c.bridge.newtons_per_count)},
            'load_cells': {
                'record': c.bridge.calibration_record,
                'revision': c.bridge.calibration_revision,
                'status': c.bridge.scale_status, 'stances': c.bridge.scale_stances,
                'stance_active': c.bridge.scale_stance_active},
        }

    def _send_snapshot(self, seq: int) -> str | None:
        return send_snapshot(self._emit, seq, self.snapshot())


def pack_record(record: SuiteCycle, out: Records) -> None:
    """The host's pack hook: the cycle's record of this period into the slot."""
    record.pack_into(out)


def suite_process_spec(spec: CycleSpec, *, n_joints: int, n_cells: int,
                       realtime: Mapping[str, float] | None = None, bus_log: str = '',
                       slots: int = 4096, on_face_lost: str = 'keep') -> ProcessSpec:
    """The ProcessSpec of the suite's cycle: its factory, record and real-time settings.

    Args:
        spec: the cycle.
        n_joints: the bridge's joints.
        n_cells: the bridge's load cells.
        realtime: `realtime_priority`, `cpu_latency_us`, `busy_wait_us`, `lock_memory` (the
            parameters).
        bus_log: `SuiteCycle`'s bus_log.
        slots: records the ring holds.
        on_face_lost: what the child does once the face is gone ('keep' / 'stop').
    """
    return ProcessSpec(
        factory=SUITE_FACTORY, kwargs={'spec': spec, 'bus_log': bus_log},
        fields=suite_fields(n_joints, n_cells, spec.run is not None), pack=SUITE_PACK,
        period_s=_period_of(spec), slots=slots, on_face_lost=on_face_lost,
        name='suite-cycle', **realtime_settings(realtime))


def _period_of(spec: CycleSpec) -> float:
    return 1.0 / load_bridge(spec.bridge_file, spec.interface, spec.channel).loop_rate_hz
