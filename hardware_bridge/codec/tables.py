"""The codec's tables: every DBC message compiled once into a `FrameSpec`, and its value types."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Final, NamedTuple

from cantools.database.can import Message as DbcMessage
from cantools.database.can import Signal

#: The kinds of rejected frames the decoder counts (plus `decoded` for the good ones).
BAD_FRAME_KINDS: Final[tuple[str, ...]] = (
    'unknown_id',  # arbitration id not in the codec's message set
    'wrong_length',  # DLC / data length differs from the DBC length
    'wrong_format',  # extended id, remote frame, or FD flag not matching the DBC
    'error_frame',  # a CAN error frame delivered by the interface
    'out_of_range',  # a signal outside the DBC [min|max] range
)

#: CAN FD data lengths (ISO 11898-1): a DBC FD message must have one of these.
FD_LENGTHS: Final[frozenset[int]] = frozenset((*range(9), 12, 16, 20, 24, 32, 48, 64))

_STRUCT_CODES: Final[dict[tuple[int, bool], str]] = {
    (8, False): 'B',
    (8, True): 'b',
    (16, False): 'H',
    (16, True): 'h',
    (32, False): 'I',
    (32, True): 'i',
    (64, False): 'Q',
    (64, True): 'q',
}


class CodecError(ValueError):
    """A frame could not be encoded (unknown message, wrong signals, value out of range)."""


@dataclass(frozen=True)
class SignalSpec:
    """One signal of a frame, compiled from the DBC for the fast path.

    Attributes:
        name: DBC signal name.
        start_bit: little-endian (Intel) start bit, LSB of the signal.
        length_bits: signal width in bits.
        is_signed: two's complement raw value.
        scale: physical = raw * scale + offset.
        offset: physical offset.
        raw_min: smallest raw value the width allows.
        raw_max: largest raw value the width allows.
        phys_min: DBC minimum, or None when the DBC leaves it unset.
        phys_max: DBC maximum, or None when the DBC leaves it unset.
    """

    name: str
    start_bit: int
    length_bits: int
    is_signed: bool
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    phys_min: float | None
    phys_max: float | None

    @property
    def is_identity(self) -> bool:
        """True when physical value == raw integer (scale 1, offset 0)."""
        return self.scale == 1 and self.offset == 0


@dataclass(frozen=True)
class FrameSpec:
    """One DBC message compiled into shift/mask or struct tables.

    Attributes:
        name: DBC message name.
        frame_id: 11- or 29-bit arbitration id.
        length: data length in bytes.
        is_fd: CAN FD frame (sent with bit-rate switch).
        is_extended_id: 29-bit identifier.
        senders: DBC sender nodes (the board that transmits it).
        signals: signals in ascending start-bit order.
        struct_format: a `struct` format covering the whole payload when every signal is
            byte-aligned little-endian 8/16/32/64 bits, else None (shift/mask path).
        checked: signals that carry a DBC [min|max] range to check.
    """

    name: str
    frame_id: int
    length: int
    is_fd: bool
    is_extended_id: bool
    senders: tuple[str, ...]
    signals: tuple[SignalSpec, ...]
    struct_format: str | None
    checked: tuple[SignalSpec, ...]

    @property
    def signal_names(self) -> tuple[str, ...]:
        """The signal names in ascending start-bit order."""
        return tuple(s.name for s in self.signals)


class DecodedFrame(NamedTuple):
    """A successfully decoded frame.

    Attributes:
        name: DBC message name.
        frame_id: arbitration id.
        signals: signal name -> value (int when scale is 1 and offset 0, else float).
        timestamp_s: the python-can receive timestamp of the message.
    """

    name: str
    frame_id: int
    signals: dict[str, int | float]
    timestamp_s: float


@dataclass
class DecodeCounters:
    """Per-kind counts of decoded and rejected frames (mutable, owned by one codec).

    Attributes:
        decoded: frames decoded successfully.
        unknown_id: frames with an id outside the codec's message set.
        wrong_length: frames whose length differs from the DBC.
        wrong_format: extended id / remote frame / FD-flag mismatch.
        error_frame: CAN error frames.
        out_of_range: frames with a signal outside its DBC range.
        last_error: human-readable reason of the last rejected frame ('' if none).
    """

    decoded: int = 0
    unknown_id: int = 0
    wrong_length: int = 0
    wrong_format: int = 0
    error_frame: int = 0
    out_of_range: int = 0
    last_error: str = field(default='')

    @property
    def rejected(self) -> int:
        """Total of all rejected frames."""
        return (
            self.unknown_id
            + self.wrong_length
            + self.wrong_format
            + self.error_frame
            + self.out_of_range
        )

    def as_dict(self) -> dict[str, int]:
        """Return the counts as a plain dict (kind -> count, plus `decoded`)."""
        return {
            'decoded': self.decoded,
            'unknown_id': self.unknown_id,
            'wrong_length': self.wrong_length,
            'wrong_format': self.wrong_format,
            'error_frame': self.error_frame,
            'out_of_range': self.out_of_range,
        }


def _compile_signal(sig: Signal) -> SignalSpec:
    if sig.byte_order != 'little_endian':
        msg = f'signal {sig.name}: only little-endian (Intel, @1) signals are supported'
        raise CodecError(msg)
    if getattr(sig, 'is_float', False):
        msg = f'signal {sig.name}: float signals are not supported'
        raise CodecError(msg)
    if sig.is_multiplexer or sig.multiplexer_ids:
        msg = f'signal {sig.name}: multiplexed signals are not supported'
        raise CodecError(msg)
    n = int(sig.length)
    if sig.is_signed:
        raw_min, raw_max = -(1 << (n - 1)), (1 << (n - 1)) - 1
    else:
        raw_min, raw_max = 0, (1 << n) - 1
    return SignalSpec(
        name=sig.name,
        start_bit=int(sig.start),
        length_bits=n,
        is_signed=bool(sig.is_signed),
        scale=float(sig.scale),
        offset=float(sig.offset),
        raw_min=raw_min,
        raw_max=raw_max,
        phys_min=None if sig.minimum is None else float(sig.minimum),
        phys_max=None if sig.maximum is None else float(sig.maximum),
    )


def _struct_format(length: int, signals: tuple[SignalSpec, ...]) -> str | None:
    fmt = ['<']
    bit = 0
    for s in signals:
        code = _STRUCT_CODES.get((s.length_bits, s.is_signed))
        if code is None or s.start_bit % 8 or s.start_bit < bit:
            return None
        gap = (s.start_bit - bit) // 8
        if gap:
            fmt.append(f'{gap}x')
        fmt.append(code)
        bit = s.start_bit + s.length_bits
    if bit > 8 * length:
        return None
    tail = length - bit // 8
    if tail:
        fmt.append(f'{tail}x')
    return ''.join(fmt)


def compile_message(message: DbcMessage) -> FrameSpec:
    """Compile one cantools message into a `FrameSpec` (tables for the fast path).

    Raises:
        CodecError: an unsupported signal (big-endian, float, multiplexed) or a bad FD length.
    """
    compiled = (_compile_signal(s) for s in message.signals)
    signals = tuple(sorted(compiled, key=lambda s: s.start_bit))
    for a, b in itertools.pairwise(signals):
        if a.start_bit + a.length_bits > b.start_bit:
            msg = f'message {message.name}: signals {a.name} and {b.name} overlap'
            raise CodecError(msg)
    if signals and signals[-1].start_bit + signals[-1].length_bits > 8 * message.length:
        msg = f'message {message.name}: signal {signals[-1].name} runs past {message.length} bytes'
        raise CodecError(msg)
    if message.is_fd and message.length not in FD_LENGTHS:
        msg = f'message {message.name}: {message.length} bytes is not a CAN FD data length'
        raise CodecError(msg)
    if not message.is_fd and message.length > 8:
        msg = f'message {message.name}: {message.length} bytes needs CAN FD (VFrameFormat)'
        raise CodecError(msg)
    return FrameSpec(
        name=message.name,
        frame_id=int(message.frame_id),
        length=int(message.length),
        is_fd=bool(message.is_fd),
        is_extended_id=bool(message.is_extended_frame),
        senders=tuple(message.senders),
        signals=signals,
        struct_format=_struct_format(message.length, signals),
        checked=tuple(s for s in signals if s.phys_min is not None or s.phys_max is not None),
    )
