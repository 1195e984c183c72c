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
    k = FIXED_LAYOUT_FLOATS.get(msgtype)
    if k is None or not raws:
        return None
    first = raws[0]
    if len(first) < 16 or first[:2] != _CDR_LE:
        return None
    strlen = int.from_bytes(first[12:16], 'little')
    offset = 4 + ((8 + 4 + strlen + 7) // 8) * 8      # floats start here (8-aligned body)
    length = offset + 8 * k
    if len(first) != length or any(len(r) != length for r in raws):
        return None
    data = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), length)
    if np.any(data[:, 0:2] != np.frombuffer(_CDR_LE, dtype=np.uint8)):
        return None
    if np.any(np.ascontiguousarray(data[:, 12:16]).view('<u4')[:, 0] != strlen):
        return None
    sec = np.ascontiguousarray(data[:, 4:8]).view('<i4')[:, 0].astype(np.float64)
    nsec = np.ascontiguousarray(data[:, 8:12]).view('<u4')[:, 0].astype(np.float64)
    values = np.ascontiguousarray(data[:, offset:length]).view('<f8')
    return sec + nsec * 1e-9, values
