"""Core data to ROS 2 messages and back, written once against field names for rosbags and rclpy."""

from __future__ import annotations

import importlib
import json
import math
from array import array
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np

#: diagnostic_msgs/DiagnosticStatus levels.
DIAG_OK: Final = 0
DIAG_WARN: Final = 1
DIAG_ERROR: Final = 2
DIAG_STALE: Final = 3

_NS_PER_S: Final = 1_000_000_000
_INT32_MIN: Final = -(2**31)
_INT32_MAX: Final = 2**31 - 1


class MessageTypes:
    """The message classes one backend builds, resolved by their ROS 2 type names.

    Both backends take every field by keyword, so one conversion function fills either.
    They differ in two field kinds only: a `byte` (rclpy wants a 1-byte `bytes`, rosbags
    an int) and a float sequence (rclpy stores `array('d')`, rosbags a float64 ndarray).

    Args:
        resolve: type name ('sensor_msgs/msg/JointState') -> message class.
        byte: int -> the backend's value of a `byte` field.
        float_array: a float sequence -> the backend's value of a `float64[]` field.
        backend: a name for messages and repr ('rosbags' or 'rclpy').
    """

    def __init__(self, resolve: Callable[[str], Any], *, byte: Callable[[int], Any],
                 float_array: Callable[[Sequence[float]], Any], backend: str) -> None:
        self.backend = backend
        self.byte = byte
        self.float_array = float_array
        self.Time = resolve('builtin_interfaces/msg/Time')
        self.Header = resolve('std_msgs/msg/Header')
        self.String = resolve('std_msgs/msg/String')
        self.JointState = resolve('sensor_msgs/msg/JointState')
        self.Vector3 = resolve('geometry_msgs/msg/Vector3')
        self.Vector3Stamped = resolve('geometry_msgs/msg/Vector3Stamped')
        self.Point = resolve('geometry_msgs/msg/Point')
        self.PointStamped = resolve('geometry_msgs/msg/PointStamped')
        self.Wrench = resolve('geometry_msgs/msg/Wrench')
        self.WrenchStamped = resolve('geometry_msgs/msg/WrenchStamped')
        self.MultiArrayDimension = resolve('std_msgs/msg/MultiArrayDimension')
        self.MultiArrayLayout = resolve('std_msgs/msg/MultiArrayLayout')
        self.Float64MultiArray = resolve('std_msgs/msg/Float64MultiArray')
        self.KeyValue = resolve('diagnostic_msgs/msg/KeyValue')
        self.DiagnosticStatus = resolve('diagnostic_msgs/msg/DiagnosticStatus')
        self.DiagnosticArray = resolve('diagnostic_msgs/msg/DiagnosticArray')

    def __repr__(self) -> str:
        return f'MessageTypes({self.backend!r})'


def rosbags_types(typestore: Any = None) -> MessageTypes:
    """Return the rosbags classes of a typestore (default: the ROS 2 Jazzy one).

    Args:
        typestore: a rosbags Typestore; None for `get_typestore(Stores.ROS2_JAZZY)`.
    """
    if typestore is None:
        from rosbags.typesys import Stores, get_typestore

        typestore = get_typestore(Stores.ROS2_JAZZY)
    types = typestore.types

    def float_array(values: Sequence[float]) -> np.ndarray:
        return np.array(values, dtype=np.float64)

    return MessageTypes(types.__getitem__, byte=int, float_array=float_array,
                        backend='rosbags')


def _import_ros_message(name: str) -> Any:
    """Import a ROS 2 message class of a sourced install or the rclpy wheels by type name."""
    try:
        package, kind, cls = name.split('/')
    except ValueError:
        msg = f'message type name must be pkg/msg/Name, got {name!r}'
        raise ValueError(msg) from None
    return getattr(importlib.import_module(f'{package}.{kind}'), cls)


def ros_types() -> MessageTypes:
    """Return the rclpy message classes (imports the ROS 2 message packages: nodes only)."""
    return MessageTypes(_import_ros_message, byte=lambda v: bytes((v,)),
                        float_array=lambda values: array('d', values), backend='rclpy')


# -- core data -> messages ------------------------------------------------------------------


def split_stamp(t_s: float) -> tuple[int, int]:
    """Split a time in seconds into (sec, nanosec) with 0 <= nanosec < 1e9.

    Raises:
        ValueError: a non-finite time.
    """
    if not math.isfinite(t_s):
        msg = f'a stamp must be finite, got {t_s}'
        raise ValueError(msg)
    return split_stamp_ns(round(t_s * _NS_PER_S))


def split_stamp_ns(t_ns: int) -> tuple[int, int]:
    """Split integer nanoseconds into (sec, nanosec), exactly (copy stamps with this).

    A float of seconds since the epoch keeps only ~0.2 µs: a stamp copied through it
    changes. Keep `time_ns(msg)` and rebuild with `stamp_ns` to copy one exactly.

    Raises:
        ValueError: sec outside builtin_interfaces/Time's int32 range.
    """
    sec, nanosec = divmod(int(t_ns), _NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        msg = f'a stamp of {sec} s is outside the int32 seconds of builtin_interfaces/Time'
        raise ValueError(msg)
    return int(sec), int(nanosec)


def stamp(types: MessageTypes, t_s: float) -> Any:
    """builtin_interfaces/Time of a time in seconds."""
    sec, nanosec = split_stamp(t_s)
    return types.Time(sec=sec, nanosec=nanosec)


def stamp_ns(types: MessageTypes, t_ns: int) -> Any:
    """builtin_interfaces/Time of integer nanoseconds (exact)."""
    sec, nanosec = split_stamp_ns(t_ns)
    return types.Time(sec=sec, nanosec=nanosec)


def header(types: MessageTypes, t_s: float, frame_id: str = '') -> Any:
    """std_msgs/Header."""
    return types.Header(stamp=stamp(types, t_s), frame_id=frame_id)


def joint_state(types: MessageTypes, stamp_s: float, name: Sequence[str],
                position: Sequence[float] = (), velocity: Sequence[float] = (),
                effort: Sequence[float] = (), frame_id: str = '') -> Any:
    """sensor_msgs/JointState (an empty sequence leaves that field empty)."""
    fa = types.float_array
    return types.JointState(header=header(types, stamp_s, frame_id), name=list(name),
                            position=fa(position), velocity=fa(velocity), effort=fa(effort))


def joint_state_from(types: MessageTypes, data: Any) -> Any:
    """sensor_msgs/JointState of an object with the message's fields.

    Args:
        types: the backend.
        data: has stamp_s, frame_id, name, position, velocity, effort (e.g. the bridge's
            JointStateData).
    """
    return joint_state(types, data.stamp_s, data.name, data.position, data.velocity,
                       data.effort, data.frame_id)


def wrench_stamped(types: MessageTypes, stamp_s: float, frame_id: str,
                   force: Sequence[float], torque: Sequence[float]) -> Any:
    """geometry_msgs/WrenchStamped from (x, y, z) force (N) and torque (N·m)."""
    v = types.Vector3
    return types.WrenchStamped(
        header=header(types, stamp_s, frame_id),
        wrench=types.Wrench(force=v(x=float(force[0]), y=float(force[1]), z=float(force[2])),
                            torque=v(x=float(torque[0]), y=float(torque[1]),
                                     z=float(torque[2]))))


def wrench_stamped_from(types: MessageTypes, data: Any) -> Any:
    """geometry_msgs/WrenchStamped of an object with stamp_s, frame_id, force, torque."""
    return wrench_stamped(types, data.stamp_s, data.frame_id, data.force, data.torque)


def float64_multi_array(types: MessageTypes, labels: Sequence[str],
                        data: Sequence[float]) -> Any:
    """std_msgs/Float64MultiArray: one dimension of len(data), its label the comma-joined labels.

    A single dimension (size = stride = n, offset 0) is the layout stock tools read as a
    vector of n values; the element names travel in its label ('a,b,c').

    Raises:
        ValueError: labels and data of different lengths, or a label with a comma.
    """
    labels = tuple(labels)
    if len(labels) != len(data):
        msg = f'{len(labels)} labels for {len(data)} values'
        raise ValueError(msg)
    if any(',' in s for s in labels):
        msg = f'labels must not contain commas, got {labels!r}'
        raise ValueError(msg)
    n = len(labels)
    dim = types.MultiArrayDimension(label=','.join(labels), size=n, stride=n)
    return types.Float64MultiArray(layout=types.MultiArrayLayout(dim=[dim], data_offset=0),
                                   data=types.float_array(data))


def float64_multi_array_from(types: MessageTypes, data: Any) -> Any:
    """std_msgs/Float64MultiArray of an object with labels and data."""
    return float64_multi_array(types, data.labels, data.data)


def point_stamped(types: MessageTypes, stamp_s: float, frame_id: str, x: float, y: float,
                  z: float = 0.0) -> Any:
    """geometry_msgs/PointStamped (m)."""
    return types.PointStamped(header=header(types, stamp_s, frame_id),
                              point=types.Point(x=float(x), y=float(y), z=float(z)))


def vector3_stamped(types: MessageTypes, stamp_s: float, frame_id: str, x: float, y: float,
                    z: float = 0.0) -> Any:
    """geometry_msgs/Vector3Stamped."""
    return types.Vector3Stamped(header=header(types, stamp_s, frame_id),
                                vector=types.Vector3(x=float(x), y=float(y), z=float(z)))


def cop_points(types: MessageTypes, estimate: Any, base_frame: str = 'base_footprint',
               left_frame: str = 'left_sole', right_frame: str = 'right_sole'
               ) -> tuple[Any, Any, Any]:
    """The `cop`, `left_foot/cop` and `right_foot/cop` points of one CoP estimate.

    Untrusted values are NaN, as in the estimate: a subscriber checks `isfinite`.

    Args:
        types: the backend.
        estimate: a `CopEstimate` (stamp_s, cop_x_in_base_m, cop_y_in_base_m,
            left_cop_in_sole_m, right_cop_in_sole_m, valid, left_valid, right_valid).
        base_frame: frame of the whole CoP.
        left_frame: frame of the left foot CoP.
        right_frame: frame of the right foot CoP.

    Returns:
        (whole, left, right) PointStamped.
    """
    nan = math.nan
    t = estimate.stamp_s
    whole = (point_stamped(types, t, base_frame, estimate.cop_x_in_base_m,
                           estimate.cop_y_in_base_m)
             if estimate.valid else point_stamped(types, t, base_frame, nan, nan))
    lx, ly = estimate.left_cop_in_sole_m if estimate.left_valid else (nan, nan)
    rx, ry = estimate.right_cop_in_sole_m if estimate.right_valid else (nan, nan)
    return (whole, point_stamped(types, t, left_frame, lx, ly),
            point_stamped(types, t, right_frame, rx, ry))


def json_text(obj: Any) -> str:
    """Serialise to strict JSON: non-finite floats become null (JSON has no NaN)."""
    return json.dumps(_finite_json(obj), sort_keys=True, separators=(',', ':'))


def _finite_json(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, np.generic):
        return _finite_json(obj.item())
    if isinstance(obj, np.ndarray):
        return _finite_json(obj.tolist())
    return obj


def string(types: MessageTypes, text: str) -> Any:
    """std_msgs/String."""
    return types.String(data=str(text))


def json_string(types: MessageTypes, obj: Any) -> Any:
    """std_msgs/String holding `obj` as strict JSON (`json_text`)."""
    return string(types, json_text(obj))


@dataclass(frozen=True, slots=True)
class DiagnosticData:
    """One diagnostic_msgs/DiagnosticStatus as plain data.

    Attributes:
        name: the status name ('biped_balance: hardware_bridge').
        level: DIAG_OK, DIAG_WARN, DIAG_ERROR or DIAG_STALE.
        message: one-line summary.
        hardware_id: the hardware it describes ('' if none).
        values: (key, value) pairs; values are turned into text.
    """

    name: str
    level: int
    message: str
    hardware_id: str = ''
    values: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        """Refuse a level that is not one of the four (the backends disagree on others)."""
        if type(self.level) is not int or self.level not in (DIAG_OK, DIAG_WARN, DIAG_ERROR,
                                                              DIAG_STALE):
            msg = f'level must be DIAG_OK, DIAG_WARN, DIAG_ERROR or DIAG_STALE, got {self.level!r}'
            raise ValueError(msg)


def _diag_value(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def diagnostic_array(types: MessageTypes, stamp_s: float,
                     statuses: Iterable[DiagnosticData]) -> Any:
    """diagnostic_msgs/DiagnosticArray of plain statuses."""
    kv = types.KeyValue
    out = [types.DiagnosticStatus(level=types.byte(s.level), name=s.name, message=s.message,
                                  hardware_id=s.hardware_id,
                                  values=[kv(key=str(k), value=_diag_value(v))
                                          for k, v in s.values])
           for s in statuses]
    return types.DiagnosticArray(header=header(types, stamp_s), status=out)


# -- messages -> plain data -----------------------------------------------------------------


def time_s(time_msg: Any) -> float:
    """Seconds of a builtin_interfaces/Time (a float: ~0.2 µs near the epoch's now)."""
    return time_msg.sec + time_msg.nanosec * 1e-9


def time_ns(time_msg: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact)."""
    return time_msg.sec * _NS_PER_S + time_msg.nanosec


class JointStateFields(NamedTuple):
    """A sensor_msgs/JointState as plain tuples (no check of lengths or values)."""

    stamp_s: float
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def read_joint_state(msg: Any) -> JointStateFields:
    """Plain fields of a JointState (either backend)."""
    h = msg.header
    return JointStateFields(time_s(h.stamp), h.frame_id, tuple(msg.name),
                            tuple(float(v) for v in msg.position),
                            tuple(float(v) for v in msg.velocity),
                            tuple(float(v) for v in msg.effort))


def read_wrench(msg: Any) -> tuple[float, str, tuple[float, float, float],
                                   tuple[float, float, float]]:
    """(stamp_s, frame_id, force xyz, torque xyz) of a WrenchStamped."""
    f = msg.wrench.force
    t = msg.wrench.torque
    return (time_s(msg.header.stamp), msg.header.frame_id, (f.x, f.y, f.z), (t.x, t.y, t.z))


def read_point(msg: Any) -> tuple[float, str, tuple[float, float, float]]:
    """(stamp_s, frame_id, (x, y, z)) of a PointStamped."""
    p = msg.point
    return time_s(msg.header.stamp), msg.header.frame_id, (p.x, p.y, p.z)


def read_vector3(msg: Any) -> tuple[float, str, tuple[float, float, float]]:
    """(stamp_s, frame_id, (x, y, z)) of a Vector3Stamped."""
    v = msg.vector
    return time_s(msg.header.stamp), msg.header.frame_id, (v.x, v.y, v.z)


def read_float64_multi_array(msg: Any) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """(labels, data) of a Float64MultiArray written by `float64_multi_array`.

    Labels are the first dimension's comma-separated label (empty when it has none).
    """
    dims = msg.layout.dim
    labels = tuple(dims[0].label.split(',')) if dims and dims[0].label else ()
    return labels, tuple(float(v) for v in msg.data)


def read_diagnostics(msg: Any) -> tuple[float, tuple[DiagnosticData, ...]]:
    """(stamp_s, statuses) of a DiagnosticArray (values kept as text)."""
    out = []
    for s in msg.status:
        level = s.level
        level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
        out.append(DiagnosticData(s.name, level, s.message, s.hardware_id,
                                  tuple((kv.key, kv.value) for kv in s.values)))
    return time_s(msg.header.stamp), tuple(out)


def _refuse_constant(name: str) -> Any:
    msg = f'std_msgs/String holds {name}, which strict JSON does not have'
    raise ValueError(msg)


def read_json_string(message: Any) -> Any:
    """The JSON object held by a std_msgs/String (ValueError if it is not JSON)."""
    try:
        return json.loads(message.data, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        msg = f'std_msgs/String does not hold JSON: {exc}'
        raise ValueError(msg) from None
