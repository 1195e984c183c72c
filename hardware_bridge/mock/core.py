"""MockHardware: the simulated robot and its A/D, counter and D/A boards, one cycle per call.

One cycle (`step`) is one pass through this module: the command frames latched, the D/A
board, the physics advanced, the sensors sampled and their frames encoded. It stays in one
module (and the frame plans built in `__init__` beside it) because the cycle is the mock's
hot loop, run every control period of every lockstep and suite run: each stage reads the
plans and counters built here directly, with no call added between them. Its parts are
the modules beside it: the parameters (`params.py`, read by `config.py`), the physics
(`physics.py`), the boards (`motor.py`, `sensors.py`), the frames' layout (`frames.py`),
the faults (`faults.py`), and what the mock reports (`reports.py`: `MockStats`,
`GroundTruth`).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace

import can
import numpy as np

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.model.loads import PiecewiseLinearProfile
from hardware_bridge.codec.frames import FrameCodec
from hardware_bridge.mock.errors import MockConfigError
from hardware_bridge.mock.faults import FaultInjector
from hardware_bridge.mock.frames import FrameMap
from hardware_bridge.mock.motor import DacBoard, DriveTrain
from hardware_bridge.mock.params import MockConfig
from hardware_bridge.mock.physics import RobotPhysics
from hardware_bridge.mock.reports import MIN_COP_FORCE_N, GroundTruth, MockStats, ground_truth
from hardware_bridge.mock.scenario import Scenario
from hardware_bridge.mock.sensors import FULL_SCALE_COUNTS, EncoderCounters, LoadCellADC

__all__ = ['MAX_CYCLE_JUMP_S', 'MAX_FRAMES_PER_BUS', 'MIN_COP_FORCE_N', 'STATUS_OVERRANGE',
           'GroundTruth', 'MockHardware', 'MockStats']

#: Longest time step one call may cover (longer jumps are refused), s.
MAX_CYCLE_JUMP_S = 1.0

#: Most frames read from one bus in one cycle (a flooded bus cannot stall the cycle).
MAX_FRAMES_PER_BUS = 256

#: Sensor-board status bit: a count sits at the end of the converter's range.
STATUS_OVERRANGE = 0x02


class MockHardware:
    """A simulated robot that answers on the boards' frames, one cycle per call.

    One cycle (`cycle(now_s)` on buses, or `step(now_s, frames)` without them):
    1. read the D/A command frames that arrived (non-blocking) and latch them;
    2. evaluate the D/A board (enable bit, 10 ms watchdog) and its actuation delay line;
    3. advance the physics from the previous cycle's time to `now_s` with the delayed
       outputs (sub-stepped at `robot.max_step_s`), ground and pushes from the scenario;
    4. sample the sensors at `now_s` and send the ADC, ENC and DAC_ACK frames.

    Time starts at `start_s`; `now_s` must not decrease and may jump at most 1 s.

    Args:
        config: the mock's configuration (None: all defaults, FD layout).
        buses: python-can buses in the layout's bus order (or one bus for everything);
            None for `step`-only use.
        start_s: mock time of the initial state, s.

    Raises:
        MockConfigError: a bad configuration or a bus list that does not fit the layout.
    """

    def __init__(
        self,
        config: MockConfig | None = None,
        buses: Sequence[can.BusABC] | None = None,
        start_s: float = 0.0,
    ) -> None:
        config = MockConfig() if config is None else config
        if not isinstance(config, MockConfig):
            msg = f'config must be a MockConfig, got {type(config).__name__}'
            raise MockConfigError(msg)
        if not math.isfinite(start_s):
            msg = f'start_s must be finite, got {start_s}'
            raise MockConfigError(msg)
        self.config = config
        layout = config.layout
        assert layout is not None  # MockConfig fills the default
        self.layout = layout
        # A private codec: its decode counters must not mix with a bridge sharing the layout.
        codec = FrameCodec(layout.codec.database, layout.codec.message_names)
        self.frames = FrameMap(replace(layout, codec=codec))
        self.codec = codec
        n_buses = len(layout.buses)
        if buses is not None:
            buses = list(buses)
            if len(buses) not in (1, n_buses):
                msg = f'the layout has {n_buses} bus(es), got {len(buses)} python-can buses'
                raise MockConfigError(msg)
        self.buses: list[can.BusABC] | None = buses
        rng = np.random.default_rng(config.seed)
        self._rng = rng
        self.scenario = config.scenario
        self.physics = RobotPhysics(config.robot, config.motors, dict(config.joints))
        sc = config.scenario
        t0 = float(start_s)
        push0 = (sc.push_x(t0), sc.push_y(t0), sc.push_z(t0))
        if config.robot.start_balanced:
            self.physics.start_balanced(sc.ground_pitch(t0), sc.ground_roll(t0), push0)
        self.drive = DriveTrain(config.motors, config.joints)
        self.dac = DacBoard(config.motors, self.frames.command_groups)
        self.adc = LoadCellADC(config.load_cells, rng)
        self.encoders = EncoderCounters(config.motors, dict(config.joints),
                                        self.physics.joint_angles_rad(), rng)
        known_ids = {self.codec.spec(m).frame_id for m in self.codec.message_names}
        self.faults = FaultInjector(config.faults, self.frames.board_of, known_ids, rng)
        self.stats = MockStats()
        self.time_s = float(start_s)
        self._cycle_index = 0
        self._counters = {f.message: 0 for f in self.frames.sensor_frames}
        self._cell_counts = [0] * len(CELL_NAMES)
        self._enc_counts = [0] * len(JOINT_NAMES)
        self._motor_nm = [0.0] * len(JOINT_NAMES)
        self._plan_scenario: Scenario | None = None
        self._plan: tuple[Callable[[float], float] | float, ...] = ()
        self._pitch = sc.ground_pitch(t0)
        self._roll = sc.ground_roll(t0)
        self.physics.settle(self._pitch, self._roll, push0)
        self._command_ids = {
            (self.codec.spec(g.message).frame_id, self.codec.spec(g.message).is_extended_id):
            g.message for g in self.frames.command_groups
        }
        # Per command frame: its name, group index and where its values sit in the decoded
        # tuple (channels, status, counter), so a command is latched without a signal dict.
        self._command_plan: dict[tuple[int, bool], tuple[
            str, int, tuple[tuple[int, int], ...], int, int]] = {}
        for g, group in enumerate(self.frames.command_groups):
            spec = self.codec.spec(group.message)
            names = spec.signal_names
            self._command_plan[(spec.frame_id, spec.is_extended_id)] = (
                group.message, g,
                tuple((joint, names.index(signal)) for signal, joint in group.channels),
                names.index(group.status_signal), names.index(group.counter_signal))
        # Per sensor frame: (bus, message, board, C-level getter of its values in signal
        # order from source values + [counter, status, last command, saturated], fast
        # encoder (struct, frame id, fd, extended) or None).
        self._sensor_plan = []
        for f in self.frames.sensor_frames:
            width = {'adc': len(CELL_NAMES), 'counter': len(JOINT_NAMES)}.get(f.board, 0)
            index = [i if i >= 0 else width - i - 1 for i in f.plan]
            getter = (operator.itemgetter(*index) if len(index) > 1
                      else (lambda row, i=index[0]: (row[i],)))
            fast = self.frames.fast_encoder(f.message)
            self._sensor_plan.append((f.bus, f.message, f.board, getter, fast))

    # -- the cycle ------------------------------------------------------------------------

    def cycle(self, now_s: float) -> int:
        """Run one cycle on the buses: read commands, advance, send this cycle's frames.

        Args:
            now_s: mock time at the end of this cycle, s.

        Returns:
            The number of frames sent.

        Raises:
            ValueError: no buses, or `now_s` non-finite, decreasing, or jumping > 1 s.
        """
        if self.buses is None:
            msg = 'cycle() needs buses; use step(now_s, frames) without them'
            raise ValueError(msg)
        out = self.step(now_s, self._read_buses())
        single = len(self.buses) == 1
        sent = 0
        for bus_index, message in out:
            bus = self.buses[0 if single else bus_index]
            try:
                bus.send(message)
                sent += 1
            except can.CanError:
                self.stats.send_errors += 1
        return sent

    def skip(self, now_s: float, periods: int) -> None:
        """Advance to `now_s` as `periods` cycles whose sensor frames never reach the bus.

        What the boards do while nobody reads them for a long time: they go on sampling
        and sending, and the frames are lost (a receive queue overflows). The commands on
        the buses are read as in `cycle`; the physics runs the whole span; every sensor
        frame's rolling counter advances by `periods`, so the next frame a reader sees
        shows the gap (lost frames) instead of one frame carrying the motion of many
        periods.

        Raises:
            ValueError: as `cycle`, or `periods` < 1.
        """
        if self.buses is None:
            msg = 'skip() needs buses'
            raise ValueError(msg)
        if periods < 1:
            msg = f'periods must be >= 1, got {periods}'
            raise ValueError(msg)
        dropped = self.step(now_s, self._read_buses())  # built (counters + 1), not sent
        self.stats.frames_sent -= len(dropped)
        self.stats.frames_lost += len(dropped) * periods
        counters = self._counters
        for name in counters:
            counters[name] = (counters[name] + periods - 1) & 0xFF

    def _read_buses(self) -> list[can.Message]:
        received: list[can.Message] = []
        for bus in self.buses:
            for _ in range(MAX_FRAMES_PER_BUS):
                try:
                    msg = bus.recv(timeout=0.0)
                except can.CanError:
                    self.stats.receive_errors += 1
                    break
                if msg is None:
                    break
                received.append(msg)
        return received

    def step(self, now_s: float, received: Iterable[can.Message] = ()) -> list[
            tuple[int, can.Message]]:
        """Run one cycle without buses: take the frames received, return those to send.

        Args:
            now_s: mock time at the end of this cycle, s.
            received: frames that arrived since the last cycle (any bus).

        Returns:
            (bus index in the layout, message) for every frame to send this cycle.

        Raises:
            ValueError: `now_s` non-finite, decreasing, or jumping more than 1 s.
        """
        if isinstance(now_s, bool) or not isinstance(now_s, (int, float)):
            msg = f'now_s must be a number of seconds, got {now_s!r}'
            raise ValueError(msg)
        now_s = float(now_s)
        dt = now_s - self.time_s
        if not math.isfinite(now_s) or dt < 0.0 or dt > MAX_CYCLE_JUMP_S:
            msg = (f'now_s = {now_s} must be finite and within [{self.time_s}, '
                   f'{self.time_s + MAX_CYCLE_JUMP_S}] (the previous cycle time + 1 s)')
            raise ValueError(msg)
        self._cycle_index += 1
        cycle = self._cycle_index
        faults = None if self.faults.idle else self.faults
        # 1. commands
        for message in received:
            self.stats.frames_received += 1
            self._take_command(message, cycle, now_s, faults)
        if faults is not None:
            for message in faults.released_incoming(cycle):
                self._take_command(message, cycle, now_s, None)
        # 2. D/A board
        applied = self.dac.update(now_s)
        # 3. physics
        if dt > 0.0:
            self._advance(self.drive.torques_nm(applied), self.time_s, now_s)
        self.time_s = now_s
        # 4. sensors and frames
        out = self._sensor_frames(cycle, now_s, faults)
        self.stats.cycles += 1
        self.stats.frames_sent += len(out)
        return out

    def _take_command(self, message: can.Message, cycle: int, now_s: float,
                      faults: FaultInjector | None) -> None:
        plan = self._command_plan.get((message.arbitration_id, bool(message.is_extended_id)))
        if plan is None:
            self.stats.frames_ignored += 1
            return
        name, g, channels, status_at, counter_at = plan
        if faults is not None and not faults.incoming(name, message, cycle, now_s):
            return
        decoded = self.codec.decode_values(message)
        if decoded is None:
            self.stats.frames_rejected += 1
            return
        self.dac.receive_values(g, decoded[1], channels, status_at, counter_at, now_s)
        self.stats.commands_applied += 1

    def _scenario_plan(self, sc: Scenario) -> tuple[
            Callable[[float], float] | float, ...]:
        """Per profile (pitch, roll, push x, y, z): its constant value, or the profile itself.

        A constant profile returns its only value whatever the time; the cycle then skips
        the call. Rebuilt whenever `scenario` is replaced.
        """
        plan: list[Callable[[float], float] | float] = []
        for profile in (sc.ground_pitch, sc.ground_roll, sc.push_x, sc.push_y, sc.push_z):
            values = profile.values
            plain = type(profile).__call__ is PiecewiseLinearProfile.__call__
            if plain and all(v == values[0] for v in values):
                plan.append(float(profile(0.0)))
            else:
                plan.append(profile)
        self._plan_scenario = sc
        self._plan = tuple(plan)
        return self._plan

    def _current_plan(self) -> tuple[Callable[[float], float] | float, ...]:
        """The plan of the scenario now set (rebuilt once after `scenario` is replaced)."""
        sc = self.scenario
        return self._plan if sc is self._plan_scenario else self._scenario_plan(sc)

    def scenario_values(self, t_s: float) -> tuple[float, float, float, float, float]:
        """The scenario's (ground pitch, roll, push x, y, z) at `t_s` (rad, N).

        What `scenario.ground_pitch(t_s)`, ... return, each constant profile read from the
        cycle's plan instead of called (a driver's per-tick ground truth).
        """
        pitch, roll, px, py, pz = self._current_plan()
        return (pitch if type(pitch) is float else pitch(t_s),  # type: ignore[operator]
                roll if type(roll) is float else roll(t_s),  # type: ignore[operator]
                px if type(px) is float else px(t_s),  # type: ignore[operator]
                py if type(py) is float else py(t_s),  # type: ignore[operator]
                pz if type(pz) is float else pz(t_s))  # type: ignore[operator]

    def _advance(self, motor_nm: list[float], t0: float, t1: float) -> None:
        self._motor_nm = motor_nm
        sc = self.scenario
        pitch, roll, push_x, push_y, push_z = self._current_plan()
        step = self.physics.step
        n = max(1, math.ceil((t1 - t0) / self.config.robot.max_step_s - 1e-9))
        # The ground at t0 is the previous cycle's end value (same profile, same instant).
        pitch0 = self._pitch
        roll0 = self._roll
        if n == 1:
            mid = 0.5 * (t0 + t1)
            h = t1 - t0
            if type(pitch) is float:
                pitch1 = pitch_mid = pitch
            else:
                pitch1 = pitch(t1)
                pitch_mid = pitch(mid)
            if type(roll) is float:
                roll1 = roll_mid = roll
            else:
                roll1 = roll(t1)
                roll_mid = roll(mid)
            step(motor_nm, h, pitch_mid, roll_mid,
                 (pitch1 - pitch0) / h, (roll1 - roll0) / h,
                 push_x if type(push_x) is float else push_x(mid),
                 push_y if type(push_y) is float else push_y(mid),
                 push_z if type(push_z) is float else push_z(mid))
            self._pitch = pitch1
            self._roll = roll1
            return
        h = (t1 - t0) / n
        for k in range(n):
            a = t0 + k * h
            b = t1 if k == n - 1 else a + h
            mid = 0.5 * (a + b)
            pitch1 = sc.ground_pitch(b)
            roll1 = sc.ground_roll(b)
            step(motor_nm, b - a, sc.ground_pitch(mid), sc.ground_roll(mid),
                 (pitch1 - pitch0) / (b - a), (roll1 - roll0) / (b - a),
                 sc.push_x(mid), sc.push_y(mid), sc.push_z(mid))
            pitch0, roll0 = pitch1, roll1
        self._pitch = pitch0
        self._roll = roll0

    def _sensor_frames(self, cycle: int, now_s: float,
                       faults: FaultInjector | None) -> list[tuple[int, can.Message]]:
        cells = self.adc.sample(self.physics.cell_forces_n)
        encs = self.encoders.sample(self.physics.joint_angles_rad())
        self._cell_counts = cells.copy()
        self._enc_counts = encs.copy()
        if faults is not None:
            faults.cell_counts(cells, now_s)
            faults.encoder_counts(encs, now_s)
        adc_status = STATUS_OVERRANGE if (
            min(cells) <= 0 or max(cells) >= FULL_SCALE_COUNTS) else 0
        frames: list[tuple[int, str, can.Message]] = []
        out: list[tuple[int, can.Message]] = []
        counters = self._counters
        message_type = can.Message
        for bus, name, board, getter, fast in self._sensor_plan:
            if faults is not None and faults.board_silent(board, now_s):
                continue
            counter = counters[name]
            counters[name] = (counter + 1) & 0xFF
            # source values, then the scalars [counter, status, last command, saturated]
            if board == 'adc':
                row = [*cells, counter, adc_status, 0, 0]
            elif board == 'counter':
                row = [*encs, counter, 0, 0, 0]
            else:
                dac = self.dac
                row = [counter, dac.status_byte(), dac.last_command_counter,
                       dac.saturated_mask()]
            values = getter(row)
            if fast is None:
                msg = self.frames.encode_values(name, list(values), now_s)
            else:
                packer, frame_id, is_fd, is_ext = fast
                msg = message_type(timestamp=now_s, arbitration_id=frame_id,
                                   is_extended_id=is_ext, is_fd=is_fd, bitrate_switch=is_fd,
                                   data=packer.pack(*values))
            if faults is None:
                out.append((bus, msg))
            else:
                frames.append((bus, name, msg))
        if faults is None:
            return out
        return faults.outgoing(frames, cycle, now_s)

    # -- ground truth ---------------------------------------------------------------------

    def truth(self) -> GroundTruth:
        """Return the ground truth at the current mock time (built on demand)."""
        sc = self.scenario
        t = self.time_s
        return ground_truth(t, self.physics, self.dac, self.config.robot.sole_y_m,
                            self._motor_nm, self._pitch, self._roll,
                            (sc.push_x(t), sc.push_y(t), sc.push_z(t)),
                            self._cell_counts, self._enc_counts)

    # -- helpers for tests and tools ------------------------------------------------------

    @property
    def cycle_index(self) -> int:
        """Cycles run so far."""
        return self._cycle_index

    def expected_counts(self, cell_forces_n: Sequence[float]) -> list[float]:
        """Noise-free counts this unit's A/D would read for the given cell forces."""
        return self.adc.ideal_counts(list(cell_forces_n))
