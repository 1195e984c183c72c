"""Fast CDR encoders of the fixed-layout bag messages (byte-equal to rosbags' serialize_cdr).

rosbags' `serialize_cdr` walks the message object field by field (~2-8 us a message here);
at 1 kHz with a dozen topics that alone would use most of the lockstep tick. The layouts of
the sensor topics are fixed for a run (same joint names, frame ids, array lengths), so each
encoder here precompiles its message into one `struct.Struct`: the constant parts (frame
id, names, counts, alignment padding) are baked in once, a message is one `pack` of the
stamp and the numbers. Tests check every encoder byte for byte against `serialize_cdr` of
the `balance_controller.messages` builders.

CDR here is what ROS 2 stores in bags: XCDR1 little endian, a 4-byte encapsulation header
(00 01 00 00), every primitive aligned to its size relative to the end of that header,
strings as uint32 length (NUL included) + bytes + NUL, sequences as uint32 count + items.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Final

#: Encapsulation header of little-endian plain CDR.
CDR_HEADER: Final[bytes] = b'\x00\x01\x00\x00'

_NS_PER_S: Final[int] = 1_000_000_000


class _Layout:
    """Builds one struct format of constant byte runs (baked) and variable fields, aligned.

    Starts with the encapsulation header as constant bytes; offsets for alignment count
    from the end of that header. `build` returns the struct and the constant runs in the
    order `pack` takes them (interleaved with the variable values).
    """

    def __init__(self) -> None:
        self._fmt = ['<']
        self._consts: list[bytes] = []
        self._pending = bytearray(CDR_HEADER)
        self._offset = 0

    def const(self, data: bytes) -> None:
        self._pending += data
        self._offset += len(data)

    def align(self, size: int) -> None:
        self.const(b'\x00' * ((-self._offset) % size))

    def const_uint32(self, value: int) -> None:
        self.align(4)
        self.const(struct.pack('<I', value))

    def const_string(self, text: str) -> None:
        raw = text.encode()
        self.const_uint32(len(raw) + 1)
        self.const(raw + b'\x00')

    def var(self, code: str, size: int, count: int = 1) -> None:
        """`count` variable primitives of struct `code` (`size` bytes each)."""
        if count == 0:
            return
        self.align(size)
        if self._pending:
            self._fmt.append(f'{len(self._pending)}s')
            self._consts.append(bytes(self._pending))
            self._pending = bytearray()
        self._fmt.append(f'{count}{code}')
        self._offset += size * count

    def build(self) -> tuple[struct.Struct, list[bytes]]:
        if self._pending:
            self._fmt.append(f'{len(self._pending)}s')
            self._consts.append(bytes(self._pending))
        return struct.Struct(''.join(self._fmt)), self._consts


def _start() -> _Layout:
    """A layout that begins with a header stamp (sec, nanosec)."""
    lay = _Layout()
    lay.var('i', 4)   # header.stamp.sec
    lay.var('I', 4)   # header.stamp.nanosec
    return lay


def split_stamp_ns(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a time in integer nanoseconds (0 <= nanosec < 1e9)."""
    return divmod(stamp_ns, _NS_PER_S)


class JointStateEncoder:
    """sensor_msgs/JointState with fixed names, frame id and array lengths.

    Args:
        names: joint names (the `name` field).
        n_position: length of `position` (0: empty).
        n_velocity: length of `velocity`.
        n_effort: length of `effort`.
        frame_id: header.frame_id.
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int,
                 frame_id: str = '') -> None:
        lay = _start()
        lay.const_string(frame_id)
        lay.const_uint32(len(names))
        for name in names:
            lay.const_string(name)
        lay.const_uint32(n_position)
        lay.var('d', 8, n_position)
        lay.const_uint32(n_velocity)
        lay.var('d', 8, n_velocity)
        lay.const_uint32(n_effort)
        lay.var('d', 8, n_effort)
        self._struct, consts = lay.build()
        self.lengths = (n_position, n_velocity, n_effort)
        self._pack = self._struct.pack
        # consts: [CDR header, frame+names+npos(+pad), nvel(+pad), neff(+pad)]; an empty
        # array merges its count into the next constant run.
        self._consts = consts
        self._plan = self._make_plan()

    def _make_plan(self):
        c = self._consts
        n_pos, n_vel, n_eff = self.lengths
        pack = self._pack
        if n_pos and n_vel and n_eff:
            h, c1, c2, c3 = c

            def enc(sec, nsec, pos, vel, eff):
                return pack(h, sec, nsec, c1, *pos, c2, *vel, c3, *eff)
        elif n_pos and not n_vel and n_eff:
            h, c1, c2 = c

            def enc(sec, nsec, pos, vel, eff):
                return pack(h, sec, nsec, c1, *pos, c2, *eff)
        elif not n_pos and not n_vel and n_eff:
            h, c1 = c

            def enc(sec, nsec, pos, vel, eff):
                return pack(h, sec, nsec, c1, *eff)
        elif n_pos and n_vel and not n_eff:
            h, c1, c2, c3 = c

            def enc(sec, nsec, pos, vel, eff):
                return pack(h, sec, nsec, c1, *pos, c2, *vel, c3)
        else:
            msg = f'JointStateEncoder: unsupported array lengths {self.lengths}'
            raise ValueError(msg)
        return enc

    def encode(self, stamp_ns: int, position: Sequence[float] = (),
               velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """CDR bytes of one message (the sequences must have the configured lengths)."""
        sec, nsec = divmod(stamp_ns, _NS_PER_S)
        return self._plan(sec, nsec, position, velocity, effort)


class _StampedFixed:
    """A stamped message whose body after the frame id is `n` float64 values."""

    def __init__(self, frame_id: str, n: int) -> None:
        lay = _start()
        lay.const_string(frame_id)
        lay.var('d', 8, n)
        self._struct, consts = lay.build()
        self._h, self._c = consts
        self._pack = self._struct.pack


class WrenchStampedEncoder(_StampedFixed):
    """geometry_msgs/WrenchStamped in one frame."""

    def __init__(self, frame_id: str) -> None:
        super().__init__(frame_id, 6)

    def encode(self, stamp_ns: int, force: Sequence[float], torque: Sequence[float]) -> bytes:
        """CDR bytes of one wrench (force xyz N, torque xyz N·m)."""
        sec, nsec = divmod(stamp_ns, _NS_PER_S)
        return self._pack(self._h, sec, nsec, self._c, *force, *torque)


class Vector3LikeEncoder(_StampedFixed):
    """geometry_msgs/PointStamped or Vector3Stamped (same layout) in one frame."""

    def __init__(self, frame_id: str) -> None:
        super().__init__(frame_id, 3)

    def encode(self, stamp_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
        """CDR bytes of one point / vector."""
        sec, nsec = divmod(stamp_ns, _NS_PER_S)
        return self._pack(self._h, sec, nsec, self._c, x, y, z)


class Float64MultiArrayEncoder:
    """std_msgs/Float64MultiArray with one dimension per label (size 1, stride 1), offset 0.

    The layout of `balance_controller.messages.float64_multi_array`.
    """

    def __init__(self, labels: Sequence[str]) -> None:
        lay = _Layout()
        lay.const_uint32(len(labels))
        for label in labels:
            lay.const_string(label)
            lay.const_uint32(1)  # size
            lay.const_uint32(1)  # stride
        lay.const_uint32(0)      # data_offset
        lay.const_uint32(len(labels))
        lay.var('d', 8, len(labels))
        self._struct, consts = lay.build()
        (self._c,) = consts
        self._pack = self._struct.pack
        self.n = len(labels)

    def encode(self, data: Sequence[float]) -> bytes:
        """CDR bytes of one array."""
        return self._pack(self._c, *data)
