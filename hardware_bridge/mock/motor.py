"""The D/A board (latch, enable, 10 ms watchdog, actuation delay) and the motor drive chain."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from biped_common.joints import JOINT_NAMES
from hardware_bridge.mock.params import JointParams, MotorParams

#: Smallest and largest D/A code.
DAC_MIN_CODE = -32768
DAC_MAX_CODE = 32767

#: DACACK_STATUS bits.
ACK_FAULT = 0x01
ACK_ENABLED = 0x02
ACK_WATCHDOG = 0x04


@dataclass(frozen=True)
class CommandGroup:
    """One D/A command frame: the joints it carries and its counter/status signals.

    Attributes:
        message: DBC message name (e.g. 'DAC_COMMAND', 'DAC_COMMAND_A').
        channels: (signal name, joint index in JOINT_NAMES) per carried channel.
        counter_signal: the frame's rolling counter signal.
        status_signal: the frame's status signal (bit0 = outputs enabled).
    """

    message: str
    channels: tuple[tuple[str, int], ...]
    counter_signal: str
    status_signal: str


class DriveTrain:
    """D/A code -> volts -> amplifier current -> motor torque -> gear -> joint torque.

    joint torque = code * full_scale / 32768 * amp_gain * kt * ratio * efficiency, with the
    code first reduced to the D/A's effective resolution (`dac_bits`). Friction is applied
    by the physics, where the joint velocity is known.

    Args:
        motors: D/A, amplifier and motor constants.
        joints: per-joint ratio and efficiency.
    """

    def __init__(self, motors: MotorParams, joints: Mapping[str, JointParams]) -> None:
        self._drop_bits = 16 - motors.dac_bits
        volts_per_code = motors.dac_full_scale_v / 32768.0
        #: N m of joint torque per D/A code, JOINT_NAMES order.
        self.nm_per_code: tuple[float, ...] = tuple(
            volts_per_code * motors.amplifier_a_per_v * motors.torque_constant_nm_per_a
            * joints[j].gear_ratio * joints[j].efficiency
            for j in JOINT_NAMES
        )
        #: Amperes of motor current per D/A code.
        self.amps_per_code: float = volts_per_code * motors.amplifier_a_per_v

    def effective_code(self, code: int) -> int:
        """The code the D/A converter actually outputs (low bits dropped below 16 bits)."""
        if self._drop_bits:
            return (code >> self._drop_bits) << self._drop_bits
        return code

    def torques_nm(self, codes: Sequence[int]) -> list[float]:
        """Joint torques for the six codes (JOINT_NAMES order), N m."""
        drop = self._drop_bits
        if drop:
            return [((c >> drop) << drop) * k
                    for c, k in zip(codes, self.nm_per_code, strict=True)]
        return [c * k for c, k in zip(codes, self.nm_per_code, strict=True)]


class DacBoard:
    """The D/A board: latches commands, enables outputs, trips its watchdog, delays actuation.

    Each command frame (group) carries some channels; a group whose last frame had the
    enable bit clear, or that has not been received for `watchdog_s`, outputs zero (the
    watchdog trips and shows in DACACK_STATUS bit2; the next frame re-arms it). The output
    codes then pass through an `actuation_delay_cycles` delay line before they drive the
    physics.

    Args:
        motors: watchdog and delay.
        groups: the command frames of the layout.
    """

    def __init__(self, motors: MotorParams, groups: Sequence[CommandGroup]) -> None:
        self.groups = tuple(groups)
        self.watchdog_s = motors.watchdog_s
        n = len(JOINT_NAMES)
        self._codes = [[0] * n for _ in self.groups]  # last received, per group
        self._enabled = [False] * len(self.groups)
        self._last_rx_s: list[float | None] = [None] * len(self.groups)
        self._start_s: float | None = None
        self._tripped = [False] * len(self.groups)
        self._line: deque[list[int]] = deque([0] * n for _ in range(motors.actuation_delay_cycles))
        #: Codes at the D/A outputs now (after enable and watchdog), JOINT_NAMES order.
        self.output_codes: list[int] = [0] * n
        #: Codes driving the physics over the current cycle (after the delay line).
        self.applied_codes: list[int] = [0] * n
        #: Counter of the last command frame latched (classic: of the first group).
        self.last_command_counter = 0
        #: Command frames latched since start.
        self.commands_received = 0
        self._group_index = {g.message: i for i, g in enumerate(self.groups)}

    def receive(self, message: str, signals: Mapping[str, int | float], now_s: float) -> None:
        """Latch a decoded command frame that arrived by `now_s`.

        Raises:
            KeyError: the message is not one of the board's command frames.
        """
        g = self._group_index[message]
        group = self.groups[g]
        codes = self._codes[g]
        for signal, joint in group.channels:
            codes[joint] = int(signals[signal])
        self._enabled[g] = bool(int(signals[group.status_signal]) & 0x01)
        self._last_rx_s[g] = now_s
        self._tripped[g] = False
        if g == 0:
            self.last_command_counter = int(signals[group.counter_signal])
        self.commands_received += 1

    def receive_values(self, g: int, values: Sequence[int | float],
                       channels: tuple[tuple[int, int], ...], status_at: int, counter_at: int,
                       now_s: float) -> None:
        """`receive` for group index `g` from the frame's values in signal order.

        Args:
            g: the group's index in `groups`.
            values: the decoded values (`FrameCodec.decode_values`).
            channels: (joint index, index in `values`) of each channel the frame carries.
            status_at: index of the status signal in `values`.
            counter_at: index of the rolling counter in `values`.
            now_s: arrival time, s.
        """
        codes = self._codes[g]
        for joint, i in channels:
            codes[joint] = int(values[i])
        self._enabled[g] = bool(int(values[status_at]) & 0x01)
        self._last_rx_s[g] = now_s
        self._tripped[g] = False
        if g == 0:
            self.last_command_counter = int(values[counter_at])
        self.commands_received += 1

    def update(self, now_s: float) -> list[int]:
        """Evaluate enable and watchdog at `now_s`, push the outputs into the delay line.

        Returns:
            The codes that drive the physics over the cycle ending at `now_s`
            (`applied_codes`).
        """
        if self._start_s is None:
            self._start_s = now_s
        out = self.output_codes
        for g, group in enumerate(self.groups):
            last = self._last_rx_s[g]
            since = now_s - (self._start_s if last is None else last)
            if since >= self.watchdog_s - 1e-9:
                self._tripped[g] = True
            live = self._enabled[g] and not self._tripped[g]
            codes = self._codes[g]
            for _, joint in group.channels:
                out[joint] = codes[joint] if live else 0
        if self._line:
            self._line.append(list(out))
            self.applied_codes = self._line.popleft()
        else:
            self.applied_codes = list(out)
        return self.applied_codes

    @property
    def watchdog_tripped(self) -> bool:
        """True if any command frame has been missing for the watchdog time."""
        return any(self._tripped)

    @property
    def outputs_enabled(self) -> bool:
        """True if every command frame enables its outputs and none has tripped."""
        return all(e and not t for e, t in zip(self._enabled, self._tripped, strict=True))

    def status_byte(self) -> int:
        """DACACK_STATUS: bit0 fault (never set by the mock), bit1 enabled, bit2 watchdog."""
        # Both flags are bools: `True in` / `False not in` are any() / all() without a
        # generator.
        tripped = True in self._tripped
        enabled = not tripped and False not in self._enabled
        return (ACK_ENABLED if enabled else 0) | (ACK_WATCHDOG if tripped else 0)

    def saturated_mask(self) -> int:
        """DACACK_SATURATED: bit k set if output channel k sits at a D/A range end."""
        codes = self.output_codes
        if min(codes) > DAC_MIN_CODE and max(codes) < DAC_MAX_CODE:
            return 0
        mask = 0
        for k, code in enumerate(codes):
            if code <= DAC_MIN_CODE or code >= DAC_MAX_CODE:
                mask |= 1 << k
        return mask
