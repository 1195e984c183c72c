"""Fast CDR encoders of the fixed-layout 1 kHz messages (byte-equal to rosbags' and rclpy's).

rosbags' `serialize_cdr` walks the message object field by field (~2-8 us a message here),
and rclpy builds a message object and serialises it in C; at 1 kHz with a dozen topics that
alone would use most of the cycle. The layouts of the sensor topics are fixed for a run
(same joint names, frame ids, array lengths), so each encoder here precompiles its message
into one `struct.Struct`: the constant parts (frame id, names, counts, alignment padding)
are baked in once, a message is one `pack` of the stamp and the numbers. The bytes go to a
bag (the lockstep runner, the suite) or to rclpy's `Publisher.publish(bytes)` (the suite,
the standalone bridge). Tests check every encoder byte for byte against `serialize_cdr` of
the `biped_common.messages` builders, and `FieldsEncoder` against
`rclpy.serialization.serialize_message` (test/hardware_bridge/nodes). Why they stay:
`bench/bench_cdr.py` prints each encoder against rosbags' build + `serialize_cdr` (a
loaded 2-core machine, quick run: 6.5-12.5x per message, one tick's 11 messages 88 us
with rosbags against 10 us).

CDR here is what ROS 2 stores in bags: XCDR1 little endian, a 4-byte encapsulation header
(00 01 00 00), every primitive aligned to its size relative to the end of that header,
strings as uint32 length (NUL included) + bytes + NUL, sequences as uint32 count + items.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any, Final

#: Encapsulation header of little-endian plain CDR.
CDR_HEADER: Final[bytes] = b'\x00\x01\x00\x00'

_NS_PER_S: Final[int] = 1_000_000_000

#: A message's fixed layout, in order: constant byte runs (bytes) and variable fields
#: (struct codes, little endian, e.g. 'i', 'I', '6d'); the bytes of a message are its parts
#: packed in turn, the variable fields filled with the values `encode` takes, in its order.
LayoutParts = tuple[bytes | str, ...]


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
        #: The layout in order: constant runs (bytes) and variable fields (struct codes
        #: such as '6d'), what `build` packs (see `LayoutParts`).
        self.parts: list[bytes | str] = []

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
        self._flush_const()
        self._fmt.append(f'{count}{code}')
        self.parts.append(f'{count}{code}')
        self._offset += size * count

    def _flush_const(self) -> None:
        if self._pending:
            self._fmt.append(f'{len(self._pending)}s')
            self._consts.append(bytes(self._pending))
            self.parts.append(bytes(self._pending))
            self._pending = bytearray()

    def build(self) -> tuple[struct.Struct, list[bytes]]:
        self._flush_const()
        return struct.Struct(''.join(self._fmt)), self._consts


def _start() -> _Layout:
    """A layout that begins with a header stamp (sec, nanosec)."""
    lay = _Layout()
    lay.var('i', 4)   # header.stamp.sec
    lay.var('I', 4)   # header.stamp.nanosec
    return lay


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
        self.parts: LayoutParts = tuple(lay.parts)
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
        self.parts: LayoutParts = tuple(lay.parts)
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
    """std_msgs/Float64MultiArray of `biped_common.messages.float64_multi_array`.

    One dimension of size = stride = n, its label the comma-joined labels, offset 0.

    Raises:
        ValueError: a label with a comma.
    """

    def __init__(self, labels: Sequence[str]) -> None:
        labels = tuple(labels)
        if any(',' in s for s in labels):
            msg = f'labels must not contain commas, got {labels!r}'
            raise ValueError(msg)
        n = len(labels)
        lay = _Layout()
        lay.const_uint32(1)              # one dimension
        lay.const_string(','.join(labels))
        lay.const_uint32(n)              # size
        lay.const_uint32(n)              # stride
        lay.const_uint32(0)              # data_offset
        lay.const_uint32(n)
        lay.var('d', 8, n)
        self._struct, consts = lay.build()
        self.parts: LayoutParts = tuple(lay.parts)
        (self._c,) = consts
        self._pack = self._struct.pack
        self.n = n

    def encode(self, data: Sequence[float]) -> bytes:
        """CDR bytes of one array (len(data) must be the number of labels)."""
        return self._pack(self._c, *data)



def stamp_ns_of(t_s: float) -> int:
    """Integer nanoseconds of a time in seconds (rounded, as the message stamps).

    The rounding of `conversion.split_stamp`: the encoders given this make the stamp the
    builders make.

    Raises:
        ValueError: a non-finite time.
    """
    if not math.isfinite(t_s):
        msg = f'a stamp must be finite, got {t_s}'
        raise ValueError(msg)
    return round(t_s * _NS_PER_S)


class FieldsEncoder:
    """CDR bytes of the field objects the `*_from` builders of `conversion` take.

    `joint_state(data)` is the bytes of `joint_state_from(types, data)` serialised, and so
    on (stamps through `stamp_ns_of`). The encoder of each constant layout (names, frame
    id, labels, array lengths) is compiled on first use and kept: at most `MAX_LAYOUTS`
    per message type, then the cache starts again.

    Raises (from the methods):
        ValueError: a non-finite stamp, a comma in a label, a JointState layout the
            encoder does not support; struct.error: a stamp outside int32 seconds, a value
            that is not a number, a data length other than the labels'.
    """

    #: Layouts kept per message type.
    MAX_LAYOUTS: Final[int] = 8

    def __init__(self) -> None:
        self._joint_states: dict[tuple, JointStateEncoder] = {}
        self._wrenches: dict[str, WrenchStampedEncoder] = {}
        self._arrays: dict[tuple[str, ...], Float64MultiArrayEncoder] = {}

    def layouts_kept(self) -> dict[str, int]:
        """How many compiled layouts are kept per message type (each <= `MAX_LAYOUTS`)."""
        return {'JointState': len(self._joint_states), 'WrenchStamped': len(self._wrenches),
                'Float64MultiArray': len(self._arrays)}

    def joint_state(self, data: Any) -> bytes:
        """sensor_msgs/JointState of an object with stamp_s, frame_id, name, position, ..."""
        pos, vel, eff = data.position, data.velocity, data.effort
        key = (data.frame_id, tuple(data.name), len(pos), len(vel), len(eff))
        enc = self._joint_states.get(key)
        if enc is None:
            enc = _keep(self._joint_states, key,
                        JointStateEncoder(key[1], *key[2:], frame_id=key[0]))
        return enc.encode(stamp_ns_of(data.stamp_s), pos, vel, eff)

    def wrench_stamped(self, data: Any) -> bytes:
        """geometry_msgs/WrenchStamped of an object with stamp_s, frame_id, force, torque."""
        enc = self._wrenches.get(data.frame_id)
        if enc is None:
            enc = _keep(self._wrenches, data.frame_id, WrenchStampedEncoder(data.frame_id))
        return enc.encode(stamp_ns_of(data.stamp_s), data.force, data.torque)

    def float64_multi_array(self, data: Any) -> bytes:
        """std_msgs/Float64MultiArray of an object with labels and data."""
        key = tuple(data.labels)
        enc = self._arrays.get(key)
        if enc is None:
            enc = _keep(self._arrays, key, Float64MultiArrayEncoder(key))
        return enc.encode(data.data)


def _keep(cache: dict, key: Any, encoder: Any) -> Any:
    """Store `encoder` under `key` (emptying a full cache first); return it."""
    if len(cache) >= FieldsEncoder.MAX_LAYOUTS:
        cache.clear()
    cache[key] = encoder
    return encoder


class CycleEncoders:
    """The encoders of one cycle's 1 kHz topics, built once for a joint and cell order.

    The lockstep runner's bag messages and the suite face's published bytes come from the
    same set: joint_states, joint_commands and the mock's truth joint states, both wrenches,
    load_cells, the whole-robot CoP (`base_footprint`) and the two per-foot CoPs.

    Args:
        joint_names: the bridge's joint order.
        cell_names: the bridge's load cells.
    """

    def __init__(self, joint_names: Sequence[str], cell_names: Sequence[str]) -> None:
        from biped_common.messages.topics import (
            BASE_FRAME,
            LEFT_SOLE_FRAME,
            RIGHT_SOLE_FRAME,
        )

        n = len(joint_names)
        self.joint_states = JointStateEncoder(joint_names, n, n, n)
        self.joint_commands = JointStateEncoder(joint_names, 0, 0, n)
        self.truth_joint_states = JointStateEncoder(joint_names, n, n, 0)
        self.left_wrench = WrenchStampedEncoder(LEFT_SOLE_FRAME)
        self.right_wrench = WrenchStampedEncoder(RIGHT_SOLE_FRAME)
        self.load_cells = Float64MultiArrayEncoder(cell_names)
        self.base_cop = Vector3LikeEncoder(BASE_FRAME)
        self.left_cop = Vector3LikeEncoder(LEFT_SOLE_FRAME)
        self.right_cop = Vector3LikeEncoder(RIGHT_SOLE_FRAME)
