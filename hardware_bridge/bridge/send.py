"""Stage 5 of the bridge cycle: encode and send the D/A frames; the D/A board's answer.

`Sender.send_round` sends one frame per command message (its rolling counter, the
outputs-enabled bit, the codes) and records, per counter of the first frame, what was sent;
`AckCheck` compares the D/A board's acknowledgement (its last applied counter, its enable
bit, its saturated channels) with that record (`dac_ack_mismatch`). The shutdown's zero
rounds are counted here too.
"""

from __future__ import annotations

import math
from typing import Final

from biped_common.faults import Fault, FaultKind
from hardware_bridge.bridge.buses import Buses
from hardware_bridge.bridge.config import BridgeConfig
from hardware_bridge.bridge.frames import (
    ACK_OUTPUTS_ENABLED,
    CMD_OUTPUTS_ENABLED,
    STATUS_FAULT,
    STATUS_WATCHDOG,
    RxMessage,
    TxMessage,
    suffix,
)
from hardware_bridge.codec.frames import FrameCodec

#: DAC_ACK lag (frames) from which a warning is raised (the mock and the boards answer
#: the previous cycle's command: lag 0).
_ACK_LAG_WARN: Final[int] = 2

#: DAC_ACK lag (frames) from which it is a fault (`dac_ack_mismatch`): the D/A board's
#: own watchdog (10 ms) zeroes its outputs by then, so the board is not following us.
ACK_LAG_FAULT: Final[int] = 10


class Sender:
    """Encodes and sends the D/A frames; counts the shutdown's zero rounds.

    Args:
        config: the bridge configuration.
        codec: the bridge's codec.
        buses: the buses (a closed bus is skipped).
        tx: the sent messages of the layout.
    """

    def __init__(self, config: BridgeConfig, codec: FrameCodec, buses: Buses,
                 tx: list[TxMessage]) -> None:
        self.config = config
        self._encode = codec.encode_values
        self._buses = buses
        self.tx = tx
        self.frames_sent = 0
        # The enable bit sent with each counter of the first D/A frame (what DAC_ACK's
        # LAST_COMMAND names); None: not sent in the last 128 frames.
        self.sent_enabled: list[bool | None] = [None] * 256
        self.sent_codes: list[list[int] | None] = [None] * 256  # ... and the codes
        self.shutdown_left: int | None = None  # zero rounds still to deliver
        self.shutdown_cycles = 0  # cycles run since begin_shutdown
        self.shutdown_frames = 0  # zero frames delivered since begin_shutdown
        self.shutdown_error = ''

    def send_round(self, codes: list[int], *, enabled: bool, now_s: float) -> list[Fault]:
        """Send one D/A frame per command message; return the errors (empty if none).

        With `enabled`, the round stops at the first failure (no later frame goes out
        enabled); the caller then sends a zero round. Never raises.
        """
        errors = []
        encode = self._encode
        status = CMD_OUTPUTS_ENABLED if enabled else 0
        sent_enabled = self.sent_enabled
        sent_codes = self.sent_codes
        states = self._buses.states
        first = self.tx[0] if self.tx else None
        for tx in self.tx:
            b = states[tx.bus_index]
            if b.bus is None:
                continue
            values = [0] * tx.n_values
            for j, k in tx.joints:
                values[k] = codes[j]
            if tx.counter_i is not None:
                values[tx.counter_i] = tx.counter
            if tx.status_i is not None:
                values[tx.status_i] = status
            try:
                b.bus.send(encode(tx.name, values), timeout=0.0)
            except Exception as exc:  # any bus error: reported, never raised
                errors.append(Fault(
                    FaultKind.BUS_ERROR,
                    f'{b.config.name} send {tx.name}: {type(exc).__name__}: {exc}',
                    subjects=(b.config.name, tx.name)))
                self._buses.error(b, now_s, f'send {tx.name}', exc, close=False)
                b.send_failed = True
                if enabled:
                    break
                continue
            self.frames_sent += 1
            c = tx.counter
            if tx is first:
                sent_enabled[c] = enabled
                sent_codes[c] = codes
                old = (c + 128) & 0xFF
                sent_enabled[old] = sent_codes[old] = None
            tx.counter = (c + 1) & 0xFF
        return errors

    def close_round(self, n_joints: int) -> tuple[bool, str]:
        """The zero round of `close()`: every bus opened once more (ignoring its back-off).

        Returns:
            (every zero frame went out, why not: '' when they did).
        """
        buses = self._buses
        for b in buses.states:
            if b.bus is None:
                buses.open(b, math.nan)
        before = self.frames_sent
        errors = self.send_round([0] * n_joints, enabled=False, now_s=math.nan)
        if not errors and self.frames_sent - before == len(self.tx):
            return True, ''
        down = [b.config.name for b in buses.states if b.bus is None]
        return False, '; '.join(errors) or f'bus(es) {down} could not be opened'

    # -- the shutdown's zero rounds -----------------------------------------------------

    def begin_shutdown(self) -> None:
        """Deliver `shutdown_zero_cycles` zero rounds from the next cycle on."""
        if self.shutdown_left is None:
            self.shutdown_left = self.config.shutdown_zero_cycles
            self.shutdown_cycles = 0
            self.shutdown_frames = 0

    @property
    def shutdown_complete(self) -> bool:
        """The zero rounds are delivered, or the shutdown gave up."""
        return self.shutdown_left == 0 or bool(self.shutdown_error)

    def shutdown_step(self, sent: int) -> None:
        """Count a shutdown cycle: a zero round only when all its frames were sent."""
        self.shutdown_cycles += 1
        self.shutdown_frames += sent
        if sent == len(self.tx):
            self.shutdown_left -= 1  # type: ignore[operator]
        if self.shutdown_left and self.shutdown_cycles >= self.config.shutdown_max_cycles:
            need = self.config.shutdown_zero_cycles * len(self.tx)
            self.shutdown_error = (
                f'shutdown gave up after {self.shutdown_cycles} cycles: '
                f'{self.shutdown_left} of {self.config.shutdown_zero_cycles} zero-torque '
                f'cycles not delivered ({self.shutdown_frames} frames sent, {need} needed)'
                f'; last error: {self._buses.last_error or "none"}'
            )


class AckCheck:
    """The D/A board's acknowledgement against what the sender sent.

    Args:
        config: the bridge configuration.
        codec: the bridge's codec.
        ack: the acknowledgement message (None: the layout has none).
        sender: what was sent (its per-counter record).
        events: the cycle's warnings (shared with the other stages).
    """

    def __init__(self, config: BridgeConfig, codec: FrameCodec, ack: RxMessage | None,
                 sender: Sender, events: list[str]) -> None:
        self.ack = ack
        self._sender = sender
        self._events = events
        self._last_i: int | None = None
        self._sat_i: int | None = None
        if ack is not None:
            ack.alarm_mask = STATUS_FAULT | STATUS_WATCHDOG
            ack_sigs = codec.spec(ack.name).signal_names
            last_sig = suffix(ack_sigs, '_LAST_COMMAND')
            sat_sig = suffix(ack_sigs, '_SATURATED')
            self._last_i = ack_sigs.index(last_sig) if last_sig else None
            self._sat_i = ack_sigs.index(sat_sig) if sat_sig else None
        # each DAC channel's converter range (DACACK_SATURATED bit k: channel k at an end)
        layout = config.layout
        self._rails = []
        for sig in config.dac_signals:
            owner = next(m for m in layout.codec.message_names
                         if sig in codec.spec(m).signal_names)
            spec = next(x for x in codec.spec(owner).signals if x.name == sig)
            self._rails.append((spec.raw_min, spec.raw_max))
        self.fault: Fault | None = None  # this cycle's DAC_ACK mismatch
        self.lag_only = False  # ... and it is only the lag (old acks of a backlog?)
        self.mismatches = 0
        self.lag: int | None = None
        self.saturated = 0

    def take(self, values: tuple[int, ...], status: int) -> None:
        """An accepted acknowledgement frame: compare it (cheaply when it agrees)."""
        sender = self._sender
        li = self._last_i
        if li is not None and sender.tx:
            last = values[li]
            if sender.frames_sent:
                lag = (sender.tx[0].counter - 1 - last) & 0xFF
                self.lag = lag
            else:
                lag = 0
            sent = sender.sent_enabled[last]
            if lag >= _ACK_LAG_WARN or sent is None or sent != bool(
                    status & ACK_OUTPUTS_ENABLED):
                self._check_ack(last, status, lag)
        if self._sat_i is not None:
            self.saturated = sat = values[self._sat_i]
            if sat:
                self._events.append(f'dac_saturated: channel mask 0x{sat:02X}')
                if li is not None:
                    self._check_saturation(values[li], sat)

    def _check_ack(self, last: int, status: int, lag: int) -> None:
        """Compare DAC_ACK (last applied counter, outputs-enabled bit) with what was sent.

        Called when the ack lags or disagrees with the frame it names (`take` checks the
        common, agreeing case inline).
        """
        if lag >= _ACK_LAG_WARN:
            self._events.append(
                f'dac_ack_lag: the D/A board applies commands {lag} frames behind'
            )
        ack_on = bool(status & ACK_OUTPUTS_ENABLED)
        sent = self._sender.sent_enabled[last]
        why = ''
        if sent is None:
            if ack_on:  # (an idle board at start-up reports disabled: nothing to compare)
                why = f'outputs enabled by a command {last} this bridge did not send'
        elif ack_on != sent and (ack_on or not status & STATUS_WATCHDOG):
            # (disabled by its watchdog: reported as the warning dac_watchdog)
            why = (f'outputs {"enabled" if ack_on else "disabled"} by command {last}, '
                   f'sent with the outputs {"enabled" if sent else "disabled"}')
        if not why and lag >= ACK_LAG_FAULT:
            why = f'its last applied command {last} is {lag} frames old'
            self.lag_only = True
        elif why:
            self.lag_only = False
        if why:
            self.mismatches += 1
            self.fault = Fault(FaultKind.DAC_ACK_MISMATCH, f'the D/A board reports {why}')

    def _check_saturation(self, last: int, sat: int) -> None:
        """DAC_ACK's saturated channels must be ones command `last` put at a range end."""
        codes = self._sender.sent_codes[last]
        commanded = 0
        if codes is not None:
            for j, (lo, hi) in enumerate(self._rails):
                if codes[j] <= lo or codes[j] >= hi:
                    commanded |= 1 << j
        extra = sat & ~commanded
        if extra and not self.fault:
            self.mismatches += 1
            self.fault = Fault(
                FaultKind.DAC_ACK_MISMATCH,
                f'the D/A board reports channels 0x{extra:02X} at the end of their range, which '
                f'command {last} did not put there')
