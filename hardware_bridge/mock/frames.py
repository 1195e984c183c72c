"""The mock's frame layer: which DBC signal carries which cell, joint, counter and status."""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Final

import can

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.codec.layout import BusLayout
from hardware_bridge.mock.errors import MockConfigError
from hardware_bridge.mock.faults import BOARD_NODES
from hardware_bridge.mock.motor import CommandGroup

#: The DAC_ACK signals, by role.
ACK_SIGNALS: Final[dict[str, str]] = {
    'counter': 'DACACK_COUNTER',
    'last_command': 'DACACK_LAST_COMMAND',
    'status': 'DACACK_STATUS',
    'saturated': 'DACACK_SATURATED',
}

#: Roles of the non-data signals in `SensorFrame.plan` (index into the scalars list).
ROLE_COUNTER: Final[int] = -1
ROLE_STATUS: Final[int] = -2
ROLE_LAST_COMMAND: Final[int] = -3
ROLE_SATURATED: Final[int] = -4

_NODE_BOARD: Final[dict[str, str]] = {node: board for board, node in BOARD_NODES.items()}


def cell_signal(cell: str) -> str:
    """DBC signal of a load cell: 'left_front_left' -> 'LC_L_FL'."""
    foot, fr, lr = cell.split('_')
    return f'LC_{foot[0].upper()}_{fr[0].upper()}{lr[0].upper()}'


def joint_token(joint: str) -> str:
    """Signal suffix of a joint: 'left_ankle_roll' -> 'L_ANKLE_ROLL', 'leg_swing' -> 'LEG_SWING'."""
    parts = joint.split('_')
    if parts[0] in ('left', 'right'):
        parts[0] = parts[0][0]
    return '_'.join(parts).upper()


#: Signal name -> cell index / joint index.
CELL_SIGNALS: Final[dict[str, int]] = {cell_signal(c): i for i, c in enumerate(CELL_NAMES)}
ENCODER_SIGNALS: Final[dict[str, int]] = {
    f'ENC_{joint_token(j)}': i for i, j in enumerate(JOINT_NAMES)}
DAC_SIGNALS: Final[dict[str, int]] = {f'DAC_{joint_token(j)}': i for i, j in enumerate(JOINT_NAMES)}


@dataclass(frozen=True)
class SensorFrame:
    """One frame a mock board sends every cycle.

    Attributes:
        message: DBC message name.
        bus: index of its bus in the layout.
        board: 'adc', 'counter' or 'dac'.
        values: (signal, index) of each data signal: a cell index (adc), a joint index
            (counter); empty for DAC_ACK.
        counter_signal: the rolling counter signal.
        status_signal: the status signal.
        plan: per signal, in the DBC's start-bit order: the value index (>= 0) or a role
            (`ROLE_COUNTER`, `ROLE_STATUS`, `ROLE_LAST_COMMAND`, `ROLE_SATURATED`).
    """

    message: str
    bus: int
    board: str
    values: tuple[tuple[str, int], ...]
    counter_signal: str
    status_signal: str
    plan: tuple[int, ...] = ()


class FrameMap:
    """The layout's frames seen from the boards: what each sends and the commands they read.

    Signals are found by name (the DBC is data, the names are the contract): `LC_<F>_<CC>`
    cells, `ENC_<JOINT>` counters, `DAC_<JOINT>` commands, `*_COUNTER` / `*_STATUS`, and the
    `DACACK_*` signals of DAC_ACK. Every cell and joint must be carried exactly once.

    Args:
        layout: the bus layout (its codec encodes and decodes the frames).

    Raises:
        MockConfigError: a message with an unknown sender or signal, a cell or joint
            carried twice or not at all.
    """

    def __init__(self, layout: BusLayout) -> None:
        self.layout = layout
        self.codec = layout.codec
        sensor: list[SensorFrame] = []
        groups: list[CommandGroup] = []
        self.command_bus: dict[str, int] = {}
        seen_cells: dict[int, str] = {}
        seen_enc: dict[int, str] = {}
        seen_dac: dict[int, str] = {}
        for bus_index, bus in enumerate(layout.buses):
            for name in bus.messages:
                spec = self.codec.spec(name)
                senders = [s for s in spec.senders if s in _NODE_BOARD or s == 'BRIDGE']
                if len(senders) != 1:
                    msg = f'message {name}: sender {spec.senders} is not one board or BRIDGE'
                    raise MockConfigError(msg)
                names = spec.signal_names
                if senders[0] == 'BRIDGE':
                    channels, counter, status = _channels('command', name, names, DAC_SIGNALS,
                                                          seen_dac)
                    groups.append(CommandGroup(name, channels, counter, status))
                    self.command_bus[name] = bus_index
                    continue
                board = _NODE_BOARD[senders[0]]
                if board == 'dac':
                    missing = sorted(set(ACK_SIGNALS.values()) - set(names))
                    extra = sorted(set(names) - set(ACK_SIGNALS.values()))
                    if missing or extra:
                        msg = f'ack message {name}: missing signals {missing}, unknown {extra}'
                        raise MockConfigError(msg)
                    sensor.append(SensorFrame(name, bus_index, board, (),
                                              ACK_SIGNALS['counter'], ACK_SIGNALS['status']))
                    continue
                table, seen = ((CELL_SIGNALS, seen_cells) if board == 'adc'
                               else (ENCODER_SIGNALS, seen_enc))
                values, counter, status = _channels(board, name, names, table, seen)
                sensor.append(SensorFrame(name, bus_index, board, values, counter, status))
        for what, seen, total in (('cell', seen_cells, CELL_NAMES),
                                  ('encoder', seen_enc, JOINT_NAMES),
                                  ('D/A channel', seen_dac, JOINT_NAMES)):
            missing = [total[i] for i in range(len(total)) if i not in seen]
            if missing:
                msg = f'the layout carries no {what} signal for {missing}'
                raise MockConfigError(msg)
        if not any(f.board == 'dac' for f in sensor):
            msg = 'the layout has no DAC_ACK message (sender DAC_BOARD)'
            raise MockConfigError(msg)
        planned = []
        for f in sensor:
            index = dict(f.values)
            roles = {f.counter_signal: ROLE_COUNTER, f.status_signal: ROLE_STATUS,
                     ACK_SIGNALS['last_command']: ROLE_LAST_COMMAND,
                     ACK_SIGNALS['saturated']: ROLE_SATURATED}
            plan = tuple(index[s] if s in index else roles[s]
                         for s in self.codec.spec(f.message).signal_names)
            planned.append(replace(f, plan=plan))
        sensor = planned
        #: Frames the boards send, in layout order.
        self.sensor_frames: tuple[SensorFrame, ...] = tuple(sensor)
        #: D/A command frames (the first one's counter is acknowledged).
        self.command_groups: tuple[CommandGroup, ...] = tuple(groups)
        #: Board of every message ('bridge' for the commands).
        self.board_of: dict[str, str] = {f.message: f.board for f in sensor}
        self.board_of.update({g.message: 'bridge' for g in groups})
        self._fast: dict[str, tuple[struct.Struct, tuple[str, ...], int, bool, bool]] = {}
        for f in sensor:
            spec = self.codec.spec(f.message)
            if spec.struct_format is not None and all(s.is_identity for s in spec.signals):
                self._fast[f.message] = (struct.Struct(spec.struct_format), spec.signal_names,
                                         spec.frame_id, spec.is_fd, spec.is_extended_id)

    def encode(self, message: str, payload: Mapping[str, int],
               timestamp_s: float = 0.0) -> can.Message:
        """Encode one of the boards' frames from its signal dict, stamped `timestamp_s`.

        Byte-aligned integer layouts (the shipped DBCs) are packed directly with the
        codec's compiled `struct` format, skipping the per-signal range checks (the mock's
        values are in range by construction: clipped counts, masked counters); other
        layouts go through `codec.encode`. Both give the same bytes (tested).
        """
        fast = self._fast.get(message)
        if fast is None:
            msg = self.codec.encode(message, payload)
            msg.timestamp = timestamp_s
            return msg
        packer, names, frame_id, is_fd, is_ext = fast
        return can.Message(timestamp=timestamp_s, arbitration_id=frame_id,
                           is_extended_id=is_ext, is_fd=is_fd, bitrate_switch=is_fd,
                           data=packer.pack(*[payload[n] for n in names]))

    def fast_encoder(self, message: str) -> tuple[struct.Struct, int, bool, bool] | None:
        """(struct, frame id, is_fd, is_extended_id) of a directly packed frame, else None.

        What `encode_values` packs with: a frame is then
        `can.Message(arbitration_id=id, is_extended_id=ext, is_fd=fd, bitrate_switch=fd,
        data=struct.pack(*values))`.
        """
        fast = self._fast.get(message)
        if fast is None:
            return None
        packer, _, frame_id, is_fd, is_ext = fast
        return packer, frame_id, is_fd, is_ext

    def encode_values(self, message: str, values: list[int], timestamp_s: float) -> can.Message:
        """Encode a frame from its values in the DBC's signal order (`SensorFrame.plan`)."""
        fast = self._fast.get(message)
        if fast is None:
            names = self.codec.spec(message).signal_names
            return self.encode(message, dict(zip(names, values, strict=True)), timestamp_s)
        packer, _, frame_id, is_fd, is_ext = fast
        return can.Message(timestamp=timestamp_s, arbitration_id=frame_id,
                           is_extended_id=is_ext, is_fd=is_fd, bitrate_switch=is_fd,
                           data=packer.pack(*values))


def _channels(what: str, message: str, names: tuple[str, ...],
              table: Mapping[str, int], seen: dict[int, str]
              ) -> tuple[tuple[tuple[str, int], ...], str, str]:
    """Return a message's data channels (signal, index), its counter and status signals.

    Raises:
        MockConfigError: a signal neither in `table` nor a counter or status, a channel
            already carried by another message, or not exactly one counter and one status.
    """
    counter = [s for s in names if s.endswith('_COUNTER')]
    status = [s for s in names if s.endswith('_STATUS')]
    channels = []
    for s in names:
        if s in table:
            _once(seen, table[s], message, s)
            channels.append((s, table[s]))
        elif s not in counter and s not in status:
            msg = f'{what} message {message}: unknown signal {s}'
            raise MockConfigError(msg)
    _one(message, 'counter', counter)
    _one(message, 'status', status)
    return tuple(channels), counter[0], status[0]


def _once(seen: dict[int, str], index: int, message: str, signal: str) -> None:
    if index in seen:
        msg = f'signal {signal} appears in {seen[index]} and {message}'
        raise MockConfigError(msg)
    seen[index] = message


def _one(message: str, role: str, found: list[str]) -> None:
    if len(found) != 1:
        msg = f'message {message}: expected one *_{role.upper()} signal, found {found}'
        raise MockConfigError(msg)
