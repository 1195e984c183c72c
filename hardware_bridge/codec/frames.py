"""DBC-driven CAN frame codec: signal dicts <-> `can.Message`, table-driven, never raising on rx.

`FrameCodec` is the engine (encode and decode per frame, the hot path); the tables it runs
on (`FrameSpec`, `SignalSpec`, compiled once from the DBC) and its value types are in
`tables`, re-exported here.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import can
import cantools
from cantools.database.can import Database

from hardware_bridge.codec.tables import BAD_FRAME_KINDS as BAD_FRAME_KINDS
from hardware_bridge.codec.tables import FD_LENGTHS as FD_LENGTHS
from hardware_bridge.codec.tables import (
    CodecError,
    DecodeCounters,
    DecodedFrame,
    FrameSpec,
    SignalSpec,
    compile_message,
)


class FrameCodec:
    """Encode and decode the frames of a DBC, through tables compiled once at load time.

    Decoding never raises: a bad frame returns None, is counted per kind in `counters`,
    and its reason is kept in `counters.last_error`. Encoding raises `CodecError` on a
    wrong call (it encodes the bridge's or the mock's own frames).

    Args:
        database: the cantools database (kept as the reference implementation).
        message_names: restrict the codec to these messages (default: all in the DBC).
    """

    def __init__(self, database: Database, message_names: Iterable[str] | None = None) -> None:
        self.database: Database = database
        if message_names is None:
            names = [m.name for m in database.messages]
        else:
            names = list(message_names)
        specs: dict[str, FrameSpec] = {}
        for name in names:
            try:
                message = database.get_message_by_name(name)
            except KeyError:
                msg = f'message {name!r} is not in the DBC'
                raise CodecError(msg) from None
            specs[name] = compile_message(message)
        self._by_name: dict[str, FrameSpec] = specs
        self._by_id: dict[tuple[int, bool], FrameSpec] = {
            (s.frame_id, s.is_extended_id): s for s in specs.values()
        }
        self._structs: dict[str, struct.Struct | None] = {
            n: (struct.Struct(s.struct_format) if s.struct_format else None)
            for n, s in specs.items()
        }
        self._fast_unpack: dict[str, tuple[struct.Struct, tuple[str, ...]] | None] = {
            n: (st, s.signal_names)
            if (st := self._structs[n]) is not None and all(x.is_identity for x in s.signals)
            else None
            for n, s in specs.items()
        }
        # Encoding through struct.pack alone checks only the raw widths: a message with
        # DBC [min|max] ranges is encoded through the checked path (`_to_raw`) instead.
        self._fast_pack: dict[str, tuple[struct.Struct, tuple[str, ...]] | None] = {
            n: None if specs[n].checked else fast for n, fast in self._fast_unpack.items()
        }
        self.counters: DecodeCounters = DecodeCounters()

    @classmethod
    def from_dbc(cls, path: str | Path, message_names: Iterable[str] | None = None) -> FrameCodec:
        """Load a DBC file and compile a codec for (a subset of) its messages.

        Raises:
            CodecError: the file is missing, unreadable, or holds an unsupported message.
        """
        path = Path(path)
        if not path.is_file():
            msg = f'DBC file not found: {path}'
            raise CodecError(msg)
        try:
            database = cantools.database.load_file(str(path), database_format='dbc')
        except Exception as exc:  # cantools raises several parser exception types
            msg = f'cannot parse DBC file {path}: {exc}'
            raise CodecError(msg) from exc
        if not isinstance(database, Database):
            msg = f'{path} is not a CAN database'
            raise CodecError(msg)
        return cls(database, message_names)

    # -- tables ---------------------------------------------------------------------------

    @property
    def message_names(self) -> tuple[str, ...]:
        """The names of the messages this codec handles."""
        return tuple(self._by_name)

    def spec(self, name: str) -> FrameSpec:
        """Return the compiled spec of a message by name.

        Raises:
            CodecError: the message is not in this codec.
        """
        try:
            return self._by_name[name]
        except KeyError:
            msg = f'message {name!r} is not in this codec (have {sorted(self._by_name)})'
            raise CodecError(msg) from None

    def spec_by_id(self, frame_id: int, is_extended_id: bool = False) -> FrameSpec | None:
        """Return the spec for an arbitration id, or None if unknown."""
        return self._by_id.get((frame_id, is_extended_id))

    # -- encode ---------------------------------------------------------------------------

    def encode_data(self, name: str, signals: Mapping[str, float]) -> bytes:
        """Encode a signal dict into the payload bytes of a message.

        Args:
            name: DBC message name.
            signals: every signal of the message (DBC names) -> physical value.

        Returns:
            The payload, `spec.length` bytes.

        Raises:
            CodecError: unknown message, missing or unknown signal names, a non-finite
                value, or a value outside the signal's raw width or DBC range.
        """
        fast = self._fast_pack.get(name)
        if fast is not None and len(signals) == len(fast[1]):
            try:
                return fast[0].pack(*[signals[n] for n in fast[1]])
            except (KeyError, struct.error):
                pass  # the checked path below names the problem
        spec = self.spec(name)
        if len(signals) != len(spec.signals):
            self._check_names(spec, signals)
        raws = []
        for s in spec.signals:
            try:
                value = signals[s.name]
            except KeyError:
                self._check_names(spec, signals)
                raise
            raws.append(self._to_raw(spec, s, value))
        packer = self._structs[name]
        if packer is not None:
            return packer.pack(*raws)
        word = 0
        for s, raw in zip(spec.signals, raws, strict=True):
            word |= (raw & ((1 << s.length_bits) - 1)) << s.start_bit
        return word.to_bytes(spec.length, 'little')

    def encode(self, name: str, signals: Mapping[str, float]) -> can.Message:
        """Encode a signal dict into a `can.Message` (FD frames with bit-rate switch).

        Raises:
            CodecError: see `encode_data`.
        """
        spec = self._by_name.get(name) or self.spec(name)
        return can.Message(
            arbitration_id=spec.frame_id,
            is_extended_id=spec.is_extended_id,
            is_fd=spec.is_fd,
            bitrate_switch=spec.is_fd,
            data=self.encode_data(name, signals),
        )

    def encode_values(self, name: str, values: Sequence[float]) -> can.Message:
        """Encode values given in `spec(name).signal_names` order (no dict) into a message.

        Raises:
            CodecError: wrong number of values, or a value the checked path refuses.
        """
        spec = self._by_name.get(name) or self.spec(name)
        fast = self._fast_pack[name]
        data = None
        if fast is not None and len(values) == len(fast[1]):
            try:
                data = fast[0].pack(*values)
            except struct.error:
                data = None  # the checked path below names the problem
        if data is None:
            if len(values) != len(spec.signals):
                msg = f'message {name}: {len(values)} values for {len(spec.signals)} signals'
                raise CodecError(msg)
            data = self.encode_data(name, dict(zip(spec.signal_names, values, strict=True)))
        return can.Message(
            arbitration_id=spec.frame_id,
            is_extended_id=spec.is_extended_id,
            is_fd=spec.is_fd,
            bitrate_switch=spec.is_fd,
            data=data,
        )

    @staticmethod
    def _check_names(spec: FrameSpec, signals: Mapping[str, float]) -> None:
        expected = set(spec.signal_names)
        given = set(signals)
        missing = sorted(expected - given)
        unknown = sorted(given - expected)
        if missing or unknown:
            msg = f'message {spec.name}: missing signals {missing}, unknown signals {unknown}'
            raise CodecError(msg)

    @staticmethod
    def _to_raw(spec: FrameSpec, s: SignalSpec, value: float) -> int:
        if s.is_identity and type(value) is int:
            raw = value
            phys = float(value)
        else:
            try:
                phys = float(value)
            except (TypeError, ValueError):
                msg = f'message {spec.name}: signal {s.name} value {value!r} is not a number'
                raise CodecError(msg) from None
            if not math.isfinite(phys):
                msg = f'message {spec.name}: signal {s.name} value {phys} is not finite'
                raise CodecError(msg)
            raw = round((phys - s.offset) / s.scale)
        if raw < s.raw_min or raw > s.raw_max:
            msg = (
                f'message {spec.name}: signal {s.name} raw value {raw} outside '
                f'[{s.raw_min}, {s.raw_max}]'
            )
            raise CodecError(msg)
        if (s.phys_min is not None and phys < s.phys_min) or (
            s.phys_max is not None and phys > s.phys_max
        ):
            msg = (
                f'message {spec.name}: signal {s.name} value {phys} outside DBC range '
                f'[{s.phys_min}, {s.phys_max}]'
            )
            raise CodecError(msg)
        return raw

    # -- decode ---------------------------------------------------------------------------

    def decode(self, message: can.Message) -> DecodedFrame | None:
        """Decode a received frame into a signal dict; never raises.

        Returns:
            The decoded frame, or None for a rejected frame (counted in `counters` by kind,
            reason in `counters.last_error`). A rejected frame yields no values at all.
        """
        out = self.decode_values(message)
        if out is None:
            return None
        spec, values = out
        return DecodedFrame(
            spec.name,
            spec.frame_id,
            dict(zip(spec.signal_names, values, strict=True)),
            float(message.timestamp),
        )

    def decode_values(
        self, message: can.Message
    ) -> tuple[FrameSpec, tuple[int | float, ...]] | None:
        """Decode a received frame into its values in `spec.signal_names` order; never raises.

        The fast path of `decode` (no dict): same checks, same counters.

        Returns:
            (spec, values) or None for a rejected frame (counted by kind).
        """
        c = self.counters
        try:
            if message.is_error_frame:
                c.error_frame += 1
                c.last_error = 'error frame'
                return None
            spec = self._by_id.get((message.arbitration_id, bool(message.is_extended_id)))
            if spec is None:
                c.unknown_id += 1
                c.last_error = f'unknown id 0x{message.arbitration_id:X}'
                return None
            if message.is_remote_frame or bool(message.is_fd) != spec.is_fd:
                c.wrong_format += 1
                c.last_error = (
                    f'{spec.name}: wrong format (remote={message.is_remote_frame}, '
                    f'fd={message.is_fd}, expected fd={spec.is_fd})'
                )
                return None
            data = message.data
            if data is None or len(data) != spec.length or message.dlc != spec.length:
                n = 0 if data is None else len(data)
                c.wrong_length += 1
                c.last_error = f'{spec.name}: {n} bytes (dlc {message.dlc}), expected {spec.length}'
                return None
            fast = self._fast_unpack[spec.name]
            values = fast[0].unpack(data) if fast is not None else self._unpack(spec, bytes(data))
            if spec.checked:
                names = spec.signal_names
                for s in spec.checked:
                    v = values[names.index(s.name)]
                    if (s.phys_min is not None and v < s.phys_min) or (
                        s.phys_max is not None and v > s.phys_max
                    ):
                        c.out_of_range += 1
                        c.last_error = (
                            f'{spec.name}: {s.name} = {v} outside [{s.phys_min}, {s.phys_max}]'
                        )
                        return None
            c.decoded += 1
            return spec, values
        except Exception as exc:  # a malformed object from a driver must not escape either
            c.wrong_format += 1
            c.last_error = f'undecodable message: {type(exc).__name__}: {exc}'
            return None

    def _unpack(self, spec: FrameSpec, data: bytes) -> tuple[int | float, ...]:
        unpacker = self._structs[spec.name]
        raws: Sequence[int | float]
        if unpacker is not None:
            raws = unpacker.unpack(data)
        else:
            word = int.from_bytes(data, 'little')
            out: list[int] = []
            for s in spec.signals:
                raw = (word >> s.start_bit) & ((1 << s.length_bits) - 1)
                if s.is_signed and raw > s.raw_max:
                    raw -= 1 << s.length_bits
                out.append(raw)
            raws = out
        return tuple(
            raw if s.is_identity else raw * s.scale + s.offset
            for s, raw in zip(spec.signals, raws, strict=True)
        )

    # -- reference ------------------------------------------------------------------------

    def reference_encode(self, name: str, signals: Mapping[str, float]) -> bytes:
        """Encode with cantools (the reference the fast path is tested against)."""
        return bytes(self.database.get_message_by_name(name).encode(dict(signals), strict=True))

    def reference_decode(self, name: str, data: bytes) -> dict[str, int | float]:
        """Decode with cantools (raw-integer choices off, scaling on)."""
        message = self.database.get_message_by_name(name)
        decoded = message.decode(data, decode_choices=False, scaling=True)
        if not isinstance(decoded, dict):  # a container message decodes to a list
            msg = f'{name} is a container message: no reference decode'
            raise CodecError(msg)
        return {k: v for k, v in decoded.items() if isinstance(v, (int, float))}
