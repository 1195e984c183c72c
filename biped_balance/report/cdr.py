"""Bulk decoding of the fixed-layout stamped messages of a bag (numpy, no per-message objects).

PointStamped, Vector3Stamped and WrenchStamped are, in little-endian CDR: the 4-byte
encapsulation header (00 01 00 00), `int32 sec`, `uint32 nanosec`, `uint32 n` + the n
bytes of frame_id (with its NUL), padding to 8 (counted from the end of the
encapsulation header), then 3 or 6 float64. When every message of a topic has the same
length and frame_id length, the whole topic is one (n, length) byte array and its columns
are read as views: ~50x faster than deserialising message by message. Anything else
(another layout, big endian, frame ids of different lengths) returns None, and the caller
deserialises those messages one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

#: float64 count after the header, per message type.
FIXED_LAYOUT_FLOATS: Final[dict[str, int]] = {
    'geometry_msgs/msg/PointStamped': 3,
    'geometry_msgs/msg/Vector3Stamped': 3,
    'geometry_msgs/msg/WrenchStamped': 6,
}

_CDR_LE: Final = b'\x00\x01'


def decode_stamped(raws: Sequence[bytes], msgtype: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Decode the messages of one fixed-layout topic at once.

    Args:
        raws: the serialised messages (CDR), all of type `msgtype`.
        msgtype: one of FIXED_LAYOUT_FLOATS.

    Returns:
        (stamp_s (n,), values (n, k)) with stamp_s = sec + nanosec * 1e-9, or None when the
        messages are not all of one little-endian layout.
    """
    if msgtype not in FIXED_LAYOUT_FLOATS or not raws:
        return None
    length = len(raws[0])
    if any(len(r) != length for r in raws):
        return None
    data = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), length)
    return decode_stamped_rows(data, msgtype)


def decode_stamped_rows(data: np.ndarray, msgtype: str) -> tuple[np.ndarray, np.ndarray] | None:
    """`decode_stamped` of messages already gathered as (n, length) uint8 rows."""
    k = FIXED_LAYOUT_FLOATS.get(msgtype)
    if k is None or data.ndim != 2 or not data.shape[0] or data.shape[1] < 16:
        return None
    first = data[0].tobytes()
    if first[:2] != _CDR_LE:
        return None
    strlen = int.from_bytes(first[12:16], 'little')
    offset = 4 + ((8 + 4 + strlen + 7) // 8) * 8      # floats start here (8-aligned body)
    length = offset + 8 * k
    if data.shape[1] != length:
        return None
    if np.any(data[:, 0:2] != np.frombuffer(_CDR_LE, dtype=np.uint8)):
        return None
    if np.any(np.ascontiguousarray(data[:, 12:16]).view('<u4')[:, 0] != strlen):
        return None
    sec, nsec = _stamp_columns(data)
    values = np.ascontiguousarray(data[:, offset:length]).view('<f8')
    return sec + nsec * 1e-9, values


def _stamp_columns(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sec = np.ascontiguousarray(data[:, 4:8]).view('<i4')[:, 0].astype(np.float64)
    nsec = np.ascontiguousarray(data[:, 8:12]).view('<u4')[:, 0].astype(np.float64)
    return sec, nsec


def header_stamps_rows(data: np.ndarray) -> np.ndarray | None:
    """Header stamps (s) of little-endian messages that start with a std_msgs/Header."""
    if data.ndim != 2 or not data.shape[0] or data.shape[1] < 12:
        return None
    if np.any(data[:, 0:2] != np.frombuffer(_CDR_LE, dtype=np.uint8)):
        return None
    sec, nsec = _stamp_columns(data)
    return sec + nsec * 1e-9


@dataclass(frozen=True)
class JointStateRows:
    """JointState messages of one layout, decoded at once.

    Attributes:
        stamp_s: header stamps (n,).
        names: the joint names every message carries, in their order.
        position, velocity, effort: (n, len(names)) each (a sequence the messages leave
            empty: (n, 0)).
    """

    stamp_s: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _align(pos: int, n: int) -> int:
    """`pos` (counted from the end of the encapsulation header) rounded up to n."""
    return (pos + n - 1) // n * n


def decode_joint_state_rows(data: np.ndarray) -> JointStateRows | None:
    """Decode (n, length) rows of sensor_msgs/JointState that share one layout.

    The layout is read from the first message (header, names, three float64 sequences);
    every other row must carry the same bytes up to the first float and the same sequence
    lengths, else None (the caller decodes message by message).
    """
    if data.ndim != 2 or not data.shape[0] or data.shape[1] < 16:
        return None
    first = data[0].tobytes()
    if first[:2] != _CDR_LE:
        return None
    body = memoryview(first)[4:]

    def u32(pos: int) -> int:
        if pos + 4 > len(body):
            raise ValueError(pos)
        return int.from_bytes(body[pos:pos + 4], 'little')

    try:
        pos = 8
        n = u32(pos)
        pos += 4 + n                          # frame_id with its NUL
        pos = _align(pos, 4)
        count = u32(pos)
        pos += 4
        names = []
        for _ in range(count):
            pos = _align(pos, 4)
            n = u32(pos)
            names.append(bytes(body[pos + 4:pos + 4 + n]).rstrip(b'\0').decode())
            pos += 4 + n
        seqs = []
        for _ in range(3):                    # position, velocity, effort
            pos = _align(pos, 4)
            k = u32(pos)
            pos += 4
            if k:
                pos = _align(pos, 8)
            seqs.append((pos, k))
            pos += 8 * k
    except (ValueError, UnicodeDecodeError):
        return None
    if pos != len(body):
        return None
    first_float = 4 + seqs[0][0]
    prefix = np.frombuffer(first[12:first_float], dtype=np.uint8)
    if np.any(data[:, 0:2] != data[0, 0:2]) or np.any(data[:, 12:first_float] != prefix):
        return None
    out = []
    for i, (start, k) in enumerate(seqs):
        if i:
            # the length field sits before the (aligned) floats: same bytes in every row
            lo, hi = 4 + seqs[i - 1][0] + 8 * seqs[i - 1][1], 4 + start
            if np.any(data[:, lo:hi] != data[0, lo:hi]):
                return None
        out.append(np.ascontiguousarray(data[:, 4 + start:4 + start + 8 * k]).view('<f8')
                   if k else np.zeros((data.shape[0], 0)))
    sec, nsec = _stamp_columns(data)
    return JointStateRows(sec + nsec * 1e-9, tuple(names), *out)
