"""Stage 1 of the bridge cycle: the clock, the frames waiting on the buses, their checks.

Per cycle: the cycle's time against the previous one (`clock_stalled`, a late cycle), every
frame waiting on every bus read (non-blocking, at most `max_frames_per_cycle` + 1 per bus:
`rx_backlog`) and decoded, each frame's rolling counter checked (lost, repeated, a second
sender), its encoder and cell values handed to their stages (all of a frame or none), then the
per-message and per-board checks (`frame_silent`, `board_silent`, board status bits,
`sensors_not_ready`).
"""

from __future__ import annotations

from typing import Final

from biped_common.faults import Fault, FaultKind
from hardware_bridge.bridge.buses import TIME_EPS_S, Buses
from hardware_bridge.bridge.cell_checks import CellStage
from hardware_bridge.bridge.config import BridgeConfig
from hardware_bridge.bridge.encoder_checks import EncoderStage
from hardware_bridge.bridge.frames import STATUS_FAULT, STATUS_OVERRANGE, STATUS_WATCHDOG, RxMessage
from hardware_bridge.bridge.send import AckCheck
from hardware_bridge.codec.frames import FrameCodec

#: A repeated or older rolling counter keeps the sequence unless it happens this many
#: times in a row (then the sequence is resynchronised to the new counter).
RESYNC_REJECTS: Final[int] = 3

_K = FaultKind


class Decoder:
    """Reads and checks the frames of one cycle; owns the cycle count and the received counts.

    Args:
        config: the bridge configuration.
        codec: the bridge's codec.
        buses: the buses.
        rx: the received messages of the layout.
        encoders: the encoder stage (takes a frame's encoder counts).
        cells: the load-cell stage (takes a frame's cell counts).
        ack: the D/A acknowledgement check (takes the ack frames).
        events: the cycle's warnings (shared with the other stages).
    """

    def __init__(self, config: BridgeConfig, codec: FrameCodec, buses: Buses,
                 rx: dict[str, RxMessage], encoders: EncoderStage, cells: CellStage,
                 ack: AckCheck, events: list[str]) -> None:
        self.config = config
        self._decode = codec.decode_values
        self._buses = buses
        self.rx = rx
        self._rx_list = list(rx.values())
        self._encoders = encoders
        self._cells = cells
        self._ack = ack
        self._ack_rx = ack.ack
        self._events = events
        boards = sorted({r.board for r in self._rx_list})
        self._board_heard: dict[str, int | None] = dict.fromkeys(boards)
        self.cycle = 0  # cycles begun
        self.last_now_s: float | None = None
        self.clock_stalls = 0
        self.late_cycles = 0  # cycles that came late (a period or more missed)
        self.late_max_missed = 0  # the most periods one late cycle missed
        self._late_missed = 0  # periods this cycle missed (0: on time)
        self._late_at = 0  # the cycle of the last late cycle
        self._late_after_s = 1.5 / config.loop_rate_hz  # a cycle this late missed a period
        self._timeout_hi_s = config.command_timeout_s + TIME_EPS_S
        self._rate_hz = config.loop_rate_hz
        self._conflicts: list[Fault] = []  # this cycle's counter_conflict faults
        self._foreign: dict[str, int] = {}  # this cycle's frames on ids the bridge sends
        self.ready = False  # every sensor sampled once
        names = list(rx)
        self.frames_received = dict.fromkeys(names, 0)
        self.frames_lost = dict.fromkeys(names, 0)
        self.counter_rejects = dict.fromkeys(names, 0)
        self.missing = dict.fromkeys(names, 0)
        self.late = dict.fromkeys(names, 0)
        self.ignored: dict[str, int] = {}
        encoders.implausible = dict.fromkeys(names, 0)

    def begin(self, now_s: float, faults: list[Fault]) -> None:
        """Start cycle `cycle + 1` at `now_s`: its clock checks (a stall, a late cycle)."""
        self.cycle += 1
        for rx in self._rx_list:
            rx.fresh = 0
            rx.late_gap = 0
        self._encoders.begin_cycle(self.cycle, now_s)
        self._cells.fresh = False
        ack = self._ack
        ack.fault = None
        ack.lag_only = False
        if self._conflicts:
            self._conflicts = []
        if self._foreign:
            self._foreign = {}
        last_now = self.last_now_s
        self.last_now_s = now_s
        self._late_missed = 0
        if last_now is not None:
            if now_s <= last_now:
                self.clock_stalls += 1
                faults.append(Fault(
                    _K.CLOCK_STALLED,
                    f'cycle time {now_s!r} s does not advance past the previous {last_now!r} s'
                ))
            elif now_s - last_now > self._late_after_s:
                self._late_cycle(now_s - last_now, faults)

    def read(self, now_s: float, faults: list[Fault]) -> None:
        """Receive and apply the frames waiting on every bus (a closed bus: reopen or fault)."""
        cyc = self.cycle
        max_frames = self.config.max_frames_per_cycle
        backlog = False
        decode = self._decode
        rx_map = self.rx
        take = self._take
        buses = self._buses
        for b in buses.states:
            b.rx_failed = b.send_failed = False
            if b.bus is None:
                if now_s >= b.reopen_at_s - TIME_EPS_S:
                    buses.open(b, now_s)
                if b.bus is None:
                    faults.append(Fault(
                        _K.BUS_DOWN, f'{b.config.name} (reopen in '
                        f'{max(0.0, b.reopen_at_s - now_s) * 1e3:.0f} ms): {buses.last_error}',
                        subjects=(b.config.name,)))
                    continue
            recv = b.bus.recv
            # One frame more than the bound is read: exactly `max_frames` waiting is no
            # backlog; a (max_frames + 1)-th frame is (it is still used).
            for _ in range(max_frames + 1):
                try:
                    msg = recv(timeout=0.0)
                    if msg is None:
                        break
                    frame = decode(msg)
                except Exception as exc:  # any bus error: reported, never raised
                    buses.error(b, now_s, 'receive', exc, close=False)
                    b.rx_failed = True
                    faults.append(Fault(
                        _K.BUS_ERROR, f'{b.config.name} receive: {type(exc).__name__}: {exc}',
                        subjects=(b.config.name,)))
                    break
                if frame is not None:
                    target = rx_map.get(frame[0].name)
                    if target is not None:
                        # the bridge's received signals are raw integers (identity scaling)
                        take(target, frame[1])  # type: ignore[arg-type]
                    else:  # a frame on an id the bridge sends: another sender on the bus
                        name = frame[0].name
                        self.ignored[name] = self.ignored.get(name, 0) + 1
                        self._foreign[name] = self._foreign.get(name, 0) + 1
            else:  # more than the bound was waiting: what was read is old
                backlog = True
                late = (f' (the frames of the late cycle {cyc - self._late_at} cycle(s) ago)'
                        if self._late_at and cyc - self._late_at <= 256 else '')
                faults.append(Fault(
                    _K.RX_BACKLOG, f'{b.config.name} has more than {max_frames} frames '
                    f'waiting{late}', subjects=(b.config.name,)))
        if backlog and self._ack.lag_only:
            # the acks read are old ones of the backlog, not a board that stopped following:
            # the backlog is the fault (its frames are old); the lag is judged once read
            self._ack.fault = None
        if self._foreign:
            faults.extend(
                Fault(_K.FOREIGN_COMMAND, f'{k} x{v} received from another sender (the bridge '
                      'alone sends this id)', subjects=(k,)) for k, v in self._foreign.items()
            )

    def check(self, faults: list[Fault]) -> None:
        """Per-message and per-board checks (strings only built when something is wrong)."""
        cyc = self.cycle
        rx_list = self._rx_list
        for rx in rx_list:
            if rx.fresh != 1 or rx.status & rx.alarm_mask:
                self._check_message(rx, faults)
        silent = self.config.board_silent_cycles
        for board, heard in self._board_heard.items():
            if heard is None:
                if cyc > silent:
                    faults.append(Fault(_K.BOARD_SILENT, f'{board} never heard in {cyc} cycles',
                                        subjects=(board,)))
            elif cyc - heard > silent:
                faults.append(Fault(_K.BOARD_SILENT, f'{board} unheard for {cyc - heard} cycles',
                                    subjects=(board,)))
        if not self.ready:
            waiting = [
                r.name for r in rx_list if r.counter is None and (r.cells or r.encoders)
            ]
            if waiting or not all(self._cells.seen) or None in self._encoders.last_raw:
                faults.append(Fault(_K.SENSORS_NOT_READY, f'waiting for {waiting}',
                                    subjects=waiting))
            else:
                self.ready = True
        jump = self._encoders.jump_event
        if jump is not None:
            faults.append(jump)
        if self._conflicts:
            faults.extend(self._conflicts)
        if self._ack.fault is not None:
            faults.append(self._ack.fault)

    # -- per frame -----------------------------------------------------------------------

    def _late_cycle(self, gap_s: float, faults: list[Fault]) -> None:
        """This cycle comes `gap_s` after the previous one: one period or more missed.

        The boards went on sending: the counters of their first frames of this cycle may
        jump over the frames lost meanwhile (`_take` allows it: `late_gap`), and the frames
        of the missed periods may all be waiting (read in order; beyond the per-cycle
        bound `rx_backlog`). A gap up to the command timeout is a warning `cycle_late`
        (the newest frame of each board is used, the command of this sample is sent). A
        longer gap is the fault `cycle_late` (first of the cycle's faults: the latched
        reason): the D/A board held the last command for longer than a command may be
        used at all; its watchdog zeroes the outputs after 10 ms anyway.
        """
        missed = round(gap_s * self._rate_hz) - 1
        if missed < 1:
            return
        self._late_missed = missed
        self._late_at = self.cycle
        self.late_cycles += 1
        if missed > self.late_max_missed:
            self.late_max_missed = missed
        allow = missed + self.config.max_counter_gap
        for rx in self._rx_list:
            rx.late_gap = allow
        if gap_s > self._timeout_hi_s:
            faults.insert(0, Fault(
                _K.CYCLE_LATE,
                f'{gap_s * 1e3:.1f} ms since the previous cycle ({missed} periods missed) > '
                f'command timeout {self.config.command_timeout_s * 1e3:.1f} ms: the D/A outputs '
                'were held that long'
            ))
        else:
            self._events.append(
                f'cycle_late: {missed} period(s) missed ({gap_s * 1e3:.1f} ms since the '
                'previous cycle)'
            )

    def _take(self, rx: RxMessage, values: tuple[int, ...]) -> None:
        """Check one decoded frame (counter, plausibility) and apply all of it or none."""
        ci = rx.counter_i
        late_gap = rx.late_gap
        if ci is not None:
            c = values[ci]
            last = rx.counter
            if last is not None:
                step = (c - last) % 256
                if step != 1:
                    if late_gap and (0 < step <= late_gap or late_gap >= 255):
                        # jumps in a late cycle, wherever they fall in the backlog (a frame
                        # sent before the stall may come first, a stall may come twice),
                        # up to the missed periods in all: the frames the board sent while
                        # the PC was late are lost, not a second sender's. A jump is seen
                        # modulo 256, never more than the frames it stands for, so what is
                        # left of the allowance still bounds the next jump; from 255 left
                        # on, any jump is explained (the counter may have wrapped).
                        step = step or 256
                        rx.late_gap = max(0, late_gap - step)
                        self.frames_lost[rx.name] += step - 1
                        self._events.append(
                            f'frames_lost: {rx.name} {step - 1} before counter {c} '
                            '(late cycle)')
                        if late_gap >= 255:
                            # the sequence (the encoders' reach, `_periods_since`) counts
                            # the most frames the allowance holds that this jump, seen
                            # modulo 256, can stand for: a late cycle's joints moved
                            rx.seq += step + 256 * max(0, (late_gap - step) // 256)
                            step = 0
                    elif step == 0 or step > self.config.max_counter_gap:
                        # A repeat or an older counter (step > 128: a stale, out-of-order
                        # frame) keeps the sequence, unless it happens 3 times in a row;
                        # a jump ahead resynchronises at once (the next frame must follow).
                        rx.rejects_in_row += 1
                        if (step != 0 and step <= 128) or rx.rejects_in_row >= RESYNC_REJECTS:
                            rx.counter = c
                            rx.rejects_in_row = 0
                        self.counter_rejects[rx.name] += 1
                        self._events.append(
                            f'counter_reject: {rx.name} counter {c} after {last} (frame dropped)'
                        )
                        self._note_reject(rx)
                        return
                    else:
                        self.frames_lost[rx.name] += step - 1
                        self._events.append(
                            f'frames_lost: {rx.name} {step - 1} before counter {c}')
                rx.seq += step
            rx.counter = c
            rx.rejects_in_row = 0
        else:
            rx.seq += 1
        if rx.encoders and not self._encoders.take(rx, values):
            return
        cyc = self.cycle
        rx.fresh += 1
        rx.heard = cyc
        rx.heard_seq = rx.seq
        rx.heard_s = self.last_now_s
        self.frames_received[rx.name] += 1
        self._board_heard[rx.board] = cyc
        if rx.status_i is not None:
            rx.status = values[rx.status_i]
        if rx.cells:
            self._cells.take(rx, values)
        if rx is self._ack_rx:
            self._ack.take(values, rx.status)

    def _note_reject(self, rx: RxMessage) -> None:
        """Count a counter reject; rejects in many recent cycles: two senders on one id."""
        cyc = self.cycle
        log = rx.reject_cycles
        if log and log[-1] == cyc:
            return
        log.append(cyc)
        n = self.config.counter_conflict_rejects
        if len(log) > n:
            del log[0]
        window = self.config.counter_conflict_window_cycles
        if len(log) == n and cyc - log[0] < window:
            self._conflicts.append(Fault(
                _K.COUNTER_CONFLICT,
                f'{rx.name} counters rejected in {n} of the last {cyc - log[0] + 1} cycles '
                f'(<= {window}): a second sender on this id?', subjects=(rx.name,)))

    def _check_message(self, rx: RxMessage, faults: list[Fault]) -> None:
        events = self._events
        if rx.fresh == 0:
            if rx.counter is not None:
                self.missing[rx.name] += 1
                events.append(f'frame_missing: {rx.name}')
            # Freshness per message: one frame of a board that sends several may stop
            # while the board's other frames keep it "heard" (board_silent misses that).
            cyc = self.cycle
            silent = self.config.board_silent_cycles
            board_heard = self._board_heard[rx.board]
            if board_heard is not None and cyc - board_heard <= silent:
                if rx.heard is None:
                    if cyc > silent:
                        faults.append(Fault(_K.FRAME_SILENT, f'{rx.name} never heard in {cyc} '
                                            'cycles', subjects=(rx.name,)))
                elif cyc - rx.heard > silent:
                    faults.append(Fault(_K.FRAME_SILENT, f'{rx.name} unheard for '
                                        f'{cyc - rx.heard} cycles', subjects=(rx.name,)))
        elif rx.fresh > 1:
            self.late[rx.name] += rx.fresh - 1
            if rx.fresh > self._late_missed + 1:  # more than a late cycle explains
                events.append(f'frames_late: {rx.name} x{rx.fresh} in one cycle')
        st = rx.status
        if rx is self._ack_rx:
            if st & STATUS_FAULT:
                faults.append(Fault(_K.DAC_FAULT, f'D/A board status 0x{st:02X}',
                                    subjects=(rx.name,)))
            if st & STATUS_WATCHDOG:
                events.append(f'dac_watchdog: D/A board status 0x{st:02X}')
        elif st:
            if st & STATUS_FAULT:
                faults.append(Fault(_K.BOARD_FAULT, f'{rx.board} status 0x{st:02X} in {rx.name}',
                                    subjects=(rx.board, rx.name)))
            if st & STATUS_OVERRANGE:
                events.append(f'board_overrange: {rx.board} in {rx.name}')
            if st & STATUS_WATCHDOG:
                events.append(f'board_watchdog: {rx.board} in {rx.name}')
