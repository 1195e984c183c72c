"""Worst-case CAN / CAN FD frame lengths (bit stuffing included) and the bus load of a frame set."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

#: Bits after the CRC field at the nominal rate: CRC delimiter, ACK slot, ACK delimiter,
#: end of frame (7), intermission (3).
_TRAILER_BITS = 1 + 1 + 1 + 7 + 3


class BusLoadError(ValueError):
    """A frame set exceeds its bus's load budget."""


def classic_frame_bits(n_bytes: int, extended_id: bool = False) -> int:
    """Return the worst-case length in bits of a classic CAN data frame.

    Stuffable region (SOF to the end of the CRC sequence): 34 + 8n bits for an 11-bit id
    (SOF 1, id 11, RTR 1, IDE 1, r0 1, DLC 4, data 8n, CRC 15), 54 + 8n for a 29-bit id.
    Worst-case stuffing inserts floor((g - 1) / 4) bits in g stuffable bits; 13 bits follow
    unstuffed (CRC delimiter, ACK 2, EOF 7, IFS 3). For 8 bytes, 11-bit id: 135 bits.

    Args:
        n_bytes: data length, 0..8.
        extended_id: 29-bit identifier.

    Raises:
        ValueError: n_bytes outside 0..8.
    """
    if not 0 <= n_bytes <= 8:
        msg = f'classic CAN carries 0..8 data bytes, got {n_bytes}'
        raise ValueError(msg)
    stuffable = (54 if extended_id else 34) + 8 * n_bytes
    return stuffable + (stuffable - 1) // 4 + _TRAILER_BITS


def fd_crc_bits(n_bytes: int) -> int:
    """Return the CAN FD CRC length: CRC17 up to 16 data bytes, CRC21 above."""
    return 17 if n_bytes <= 16 else 21


def fd_frame_bits(n_bytes: int, extended_id: bool = False) -> tuple[int, int]:
    """Return the worst-case bits of a CAN FD data frame as (nominal-rate, data-rate) bits.

    Counted (ISO 11898-1:2015), worst case:

    - nominal phase: SOF 1, id 11, RRS 1, IDE 1, FDF 1, res 1, BRS 1 = 17 bits (36 with a
      29-bit id: SRR and the 18-bit extension), plus their worst-case dynamic stuff bits
      floor((17 - 1) / 4) = 4; after the CRC: CRC delimiter 1, ACK 1, ACK delimiter 1,
      EOF 7, IFS 3 = 13 bits (the bit-rate switch points are counted at the slow rate).
    - data phase: ESI 1, DLC 4, data 8n, the remaining dynamic stuff bits of the region
      SOF..data (floor((g - 1) / 4) in total over its g bits), stuff count 4 (3-bit Gray
      count + parity), CRC 17 or 21, and the fixed stuff bits: one before the stuff count
      and one after every 4 bits of stuff count + CRC: ceil((4 + crc) / 4) = 6 (CRC17) or
      7 (CRC21).

    Args:
        n_bytes: an FD data length (0..8, 12, 16, 20, 24, 32, 48, 64).
        extended_id: 29-bit identifier.

    Raises:
        ValueError: n_bytes is not an FD data length.
    """
    if n_bytes not in (*range(9), 12, 16, 20, 24, 32, 48, 64):
        msg = f'{n_bytes} bytes is not a CAN FD data length'
        raise ValueError(msg)
    arbitration = 36 if extended_id else 17
    data_control = 1 + 4 + 8 * n_bytes
    stuff_total = (arbitration + data_control - 1) // 4
    stuff_arbitration = (arbitration - 1) // 4
    crc = fd_crc_bits(n_bytes)
    fixed_stuff = math.ceil((4 + crc) / 4)
    nominal = arbitration + stuff_arbitration + _TRAILER_BITS
    data = data_control + (stuff_total - stuff_arbitration) + 4 + crc + fixed_stuff
    return nominal, data


def frame_time_s(
    n_bytes: int,
    *,
    fd: bool,
    bitrate: int,
    data_bitrate: int | None = None,
    extended_id: bool = False,
) -> float:
    """Return the worst-case time on the wire of one frame, s.

    Args:
        n_bytes: data length.
        fd: CAN FD frame (with bit-rate switch when data_bitrate differs from bitrate).
        bitrate: nominal (arbitration) bit rate, bit/s.
        data_bitrate: FD data-phase bit rate, bit/s (default: the nominal rate).
        extended_id: 29-bit identifier.
    """
    if not fd:
        return classic_frame_bits(n_bytes, extended_id) / bitrate
    nominal, data = fd_frame_bits(n_bytes, extended_id)
    return nominal / bitrate + data / (data_bitrate or bitrate)


@dataclass(frozen=True)
class FrameLoad:
    """One frame's share of a bus.

    Attributes:
        name: DBC message name.
        n_bytes: data length.
        fd: CAN FD frame.
        nominal_bits: worst-case bits at the nominal rate (all bits for classic CAN).
        data_bits: worst-case bits at the FD data rate (0 for classic CAN).
        time_us: worst-case time on the wire, µs.
        rate_hz: frames per second.
    """

    name: str
    n_bytes: int
    fd: bool
    nominal_bits: int
    data_bits: int
    time_us: float
    rate_hz: float

    @property
    def load_percent_contribution(self) -> float:
        """This frame's share of the bus time, %."""
        return self.time_us * 1e-6 * self.rate_hz * 100.0


@dataclass(frozen=True)
class BusLoad:
    """The worst-case load of one bus.

    Attributes:
        bus: bus name.
        load_percent: busy time / wall time at the given frame rates, %.
        budget_percent: the configured budget, %.
        frames: each frame's contribution.
    """

    bus: str
    load_percent: float
    budget_percent: float
    frames: tuple[FrameLoad, ...]

    @property
    def within_budget(self) -> bool:
        """True when the load does not exceed the budget."""
        return self.load_percent <= self.budget_percent

    def describe(self) -> str:
        """One line per frame plus the total, for logs and errors."""
        rows = [
            f'{f.name} ({f.n_bytes} B{" FD" if f.fd else ""}, '
            f'{f.nominal_bits}+{f.data_bits} bits, {f.time_us:.1f} us x {f.rate_hz:g} Hz '
            f'= {f.load_percent_contribution:.1f} %)'
            for f in self.frames
        ]
        return (
            f'bus {self.bus!r}: load {self.load_percent:.1f} % (budget {self.budget_percent:.1f} %)'
            f' from {", ".join(rows)}'
        )


def compute_bus_load(
    bus: str,
    frames: Iterable[tuple[str, int, bool, bool]],
    *,
    rate_hz: float,
    bitrate: int,
    data_bitrate: int | None,
    budget_percent: float,
) -> BusLoad:
    """Compute the worst-case load of a frame set on one bus.

    Args:
        bus: bus name (for reports).
        frames: (name, n_bytes, is_fd, is_extended_id) per frame, each sent once per cycle.
        rate_hz: the loop rate (each frame's rate).
        bitrate: nominal bit rate, bit/s.
        data_bitrate: FD data bit rate, bit/s (None: nominal).
        budget_percent: the budget to compare against, %.
    """
    rows: list[FrameLoad] = []
    for name, n_bytes, fd, extended in frames:
        if fd:
            nominal, data = fd_frame_bits(n_bytes, extended)
        else:
            nominal, data = classic_frame_bits(n_bytes, extended), 0
        t = frame_time_s(
            n_bytes, fd=fd, bitrate=bitrate, data_bitrate=data_bitrate, extended_id=extended
        )
        rows.append(FrameLoad(name, n_bytes, fd, nominal, data, t * 1e6, rate_hz))
    load = sum(r.load_percent_contribution for r in rows)
    return BusLoad(bus, load, budget_percent, tuple(rows))


def check_bus_loads(loads: Sequence[BusLoad]) -> None:
    """Raise if any bus is over its budget.

    Raises:
        BusLoadError: names the bus, its load, its budget and its frames.
    """
    over = [b for b in loads if not b.within_budget]
    if over:
        msg = 'CAN layout refused, over the bus-load budget: ' + '; '.join(
            b.describe() for b in over
        )
        raise BusLoadError(msg)
