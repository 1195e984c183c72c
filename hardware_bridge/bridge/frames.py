"""The layout's messages as the bridge's stages see them: what each frame carries, where.

Built once from the codec and the configuration (`layout_messages`): per received message
its board, the positions of its rolling counter, status, cells and encoders in the decoded
value tuple, and its per-cycle bookkeeping; per sent message the positions of its DAC codes,
counter and status.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

from hardware_bridge.bridge.buses import BusState
from hardware_bridge.bridge.config import BRIDGE_NODE, BridgeConfig
from hardware_bridge.codec.frames import FrameCodec

#: Status bits of the sensor boards and of the D/A acknowledgement.
STATUS_FAULT: Final[int] = 0x01
STATUS_OVERRANGE: Final[int] = 0x02
STATUS_WATCHDOG: Final[int] = 0x04
ACK_OUTPUTS_ENABLED: Final[int] = 0x02
#: DAC_COMMAND status bit0: outputs enabled.
CMD_OUTPUTS_ENABLED: Final[int] = 0x01


def _wrap(counter_bits: int) -> tuple[int, int]:
    """The mask and half range of a wrapping counter of `counter_bits` bits."""
    return (1 << counter_bits) - 1, 1 << (counter_bits - 1)


def suffix(signals: Sequence[str], end: str) -> str | None:
    """The one signal whose name ends with `end` (None if none or several)."""
    found = [s for s in signals if s.endswith(end)]
    return found[0] if len(found) == 1 else None


class RxMessage:
    """Per received message: its board, counter/status signals and what it carries."""

    __slots__ = (
        'alarm_mask',
        'board',
        'cells',
        'counter',
        'counter_i',
        'encoders',
        'fresh',
        'heard',
        'heard_s',
        'heard_seq',
        'late_gap',
        'name',
        'reject_cycles',
        'rejects_in_row',
        'seq',
        'status',
        'status_i',
    )

    def __init__(self, name: str, board: str, counter_i: int | None, status_i: int | None) -> None:
        self.name = name
        self.board = board
        self.counter_i = counter_i  # position of the rolling counter in the value tuple
        self.status_i = status_i
        self.counter: int | None = None
        self.rejects_in_row = 0
        self.reject_cycles: list[int] = []  # distinct cycles of the last counter rejects
        self.status = 0
        # the status bits the message check reports (the D/A ack's 0x02 is its enable bit)
        self.alarm_mask = STATUS_FAULT | STATUS_OVERRANGE | STATUS_WATCHDOG
        self.fresh = 0
        # in a late cycle, until its first frame: the largest counter step that is frames
        # the board sent while the PC was late (0: not late, the normal counter check)
        self.late_gap = 0
        self.heard: int | None = None  # cycle of the last frame taken
        # frames the board sent (by its rolling counter, lost ones included) up to the last
        # one that passed the counter check; its value when the last frame was taken, and
        # the stamp (now_s) of that cycle
        self.seq = 0
        self.heard_seq = 0
        self.heard_s: float | None = None
        self.cells: list[tuple[int, int]] = []  # (cell index, value position)
        # (joint index, value position, counter mask, half range)
        self.encoders: list[tuple[int, int, int, int]] = []


class TxMessage:
    """Per sent message: value positions of its DAC codes, counter and status."""

    __slots__ = ('bus_index', 'counter', 'counter_i', 'joints', 'n_values', 'name', 'status_i')

    def __init__(
        self, name: str, bus_index: int, counter_i: int | None, status_i: int | None, n: int
    ) -> None:
        self.name = name
        self.bus_index = bus_index
        self.counter_i = counter_i
        self.status_i = status_i
        self.n_values = n
        self.counter = 0
        self.joints: list[tuple[int, int]] = []  # (joint index, value position)


def layout_messages(config: BridgeConfig, codec: FrameCodec, buses: list[BusState]
                    ) -> tuple[dict[str, RxMessage], list[TxMessage]]:
    """The received and sent messages of the layout; fills each bus's `rx` / `tx` names.

    A message the bridge node sends is a sent one (its DAC codes by joint); any other is
    received (from its first sender, its board), with its cells and encoders by index.
    """
    cell_of = {s: i for i, s in enumerate(config.cell_signals)}
    enc_of = {s: i for i, s in enumerate(config.encoder_signals)}
    dac_of = {s: i for i, s in enumerate(config.dac_signals)}
    rx_map: dict[str, RxMessage] = {}
    tx_list: list[TxMessage] = []
    for bi, bus in enumerate(config.layout.buses):
        for name in bus.messages:
            spec = codec.spec(name)
            sigs = spec.signal_names
            counter = suffix(sigs, '_COUNTER')
            status = suffix(sigs, '_STATUS')
            idx = {s: k for k, s in enumerate(sigs)}  # position in the value tuples
            counter_i = idx[counter] if counter else None
            status_i = idx[status] if status else None
            if BRIDGE_NODE in spec.senders:
                tx = TxMessage(name, bi, counter_i, status_i, len(sigs))
                tx.joints = [(dac_of[s], idx[s]) for s in sigs if s in dac_of]
                tx_list.append(tx)
                buses[bi].tx.append(name)
            else:
                board = spec.senders[0] if spec.senders else name
                rx = RxMessage(name, board, counter_i, status_i)
                rx.cells = [(cell_of[s], idx[s]) for s in sigs if s in cell_of]
                rx.encoders = [
                    (enc_of[s], idx[s], *_wrap(config.encoders[enc_of[s]].counter_bits))
                    for s in sigs
                    if s in enc_of
                ]
                rx_map[name] = rx
                buses[bi].rx.append(name)
    return rx_map, tx_list
