"""The hand-written CDR encoders against rosbags' serializer, message by message and per tick.

For every message the cycle records at 1 kHz (`CycleEncoders`: joint_states, joint_commands,
the truth joint states, both wrenches, load_cells, three CoPs), two ways to its CDR bytes:

- rosbags: the message object built with the `biped_common.messages` builders and
  serialised with the Jazzy typestore's `serialize_cdr` (what the bag would cost without
  the encoders);
- encoder: one `encode` of the precompiled `biped_common.messages.cdr` encoder.

Both give the same bytes (checked here before timing, and byte for byte in
test/biped_common/messages/test_cdr.py). Each way is timed over the same inputs with
perf_counter_ns; the figures are the median per message (us) and the ratio rosbags /
encoder; `tick` is the sum over one tick's 11 messages. Run: `python bench/run.py --only cdr`
(quiet machine: the ratio is what decides whether the encoder stays).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from rosbags.typesys import Stores, get_typestore

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    Float64MultiArrayEncoder,
    JointStateEncoder,
    Vector3LikeEncoder,
    WrenchStampedEncoder,
    float64_multi_array,
    joint_state,
    point_stamped,
    rosbags_types,
    wrench_stamped,
)
from biped_common.messages.topics import BASE_FRAME, LEFT_SOLE_FRAME

_STORE = get_typestore(Stores.ROS2_JAZZY)
_TYPES = rosbags_types(_STORE)
_NS = 1_000_000_000

#: (name, count per tick, msgtype, rosbags way(t_s, k), encoder way(ns, k)).
Case = tuple[str, int, str, Callable[[float, int], object], Callable[[int, int], bytes]]


def _cases() -> list[Case]:
    n = len(JOINT_NAMES)
    js, cmd, truth = (JointStateEncoder(JOINT_NAMES, n, n, n),
                      JointStateEncoder(JOINT_NAMES, 0, 0, n),
                      JointStateEncoder(JOINT_NAMES, n, n, 0))
    wrench, cells = WrenchStampedEncoder(LEFT_SOLE_FRAME), Float64MultiArrayEncoder(CELL_NAMES)
    point = Vector3LikeEncoder(BASE_FRAME)

    values = [[math.sin(0.001 * k + i) for i in range(8)] for k in range(64)]

    def vec(k: int, m: int) -> list[float]:  # the same inputs for both ways, precomputed
        return values[k % 64][:m]

    return [
        ('joint_states', 1, 'sensor_msgs/msg/JointState',
         lambda t, k: joint_state(_TYPES, t, JOINT_NAMES, vec(k, n), vec(k, n), vec(k, n)),
         lambda ns, k: js.encode(ns, vec(k, n), vec(k, n), vec(k, n))),
        ('joint_commands', 1, 'sensor_msgs/msg/JointState',
         lambda t, k: joint_state(_TYPES, t, JOINT_NAMES, effort=vec(k, n)),
         lambda ns, k: cmd.encode(ns, (), (), vec(k, n))),
        ('truth_joint_states', 1, 'sensor_msgs/msg/JointState',
         lambda t, k: joint_state(_TYPES, t, JOINT_NAMES, vec(k, n), vec(k, n)),
         lambda ns, k: truth.encode(ns, vec(k, n), vec(k, n))),
        ('wrench', 2, 'geometry_msgs/msg/WrenchStamped',
         lambda t, k: wrench_stamped(_TYPES, t, LEFT_SOLE_FRAME, vec(k, 3), vec(k + 1, 3)),
         lambda ns, k: wrench.encode(ns, vec(k, 3), vec(k + 1, 3))),
        ('load_cells', 1, 'std_msgs/msg/Float64MultiArray',
         lambda t, k: float64_multi_array(_TYPES, CELL_NAMES, vec(k, len(CELL_NAMES))),
         lambda ns, k: cells.encode(vec(k, len(CELL_NAMES)))),
        ('cop', 3, 'geometry_msgs/msg/PointStamped',
         lambda t, k: point_stamped(_TYPES, t, BASE_FRAME, *vec(k, 2)),
         lambda ns, k: point.encode(ns, *vec(k, 2))),
    ]


def _time(fn: Callable[[int], object], count: int) -> np.ndarray:
    clock = time.perf_counter_ns
    out = np.empty(count)
    for k in range(count):
        t0 = clock()
        fn(k)
        out[k] = clock() - t0
    return out / 1000.0


def run(quick: bool = False) -> list[dict]:
    """Median us per message each way and their ratio; the same summed over a tick."""
    count = 300 if quick else 20_000
    rows: list[dict] = []
    tick_rosbags = tick_encoder = 0.0
    ser = _STORE.serialize_cdr
    for name, per_tick, msgtype, build, encode in _cases():
        for k in (0, 7):  # same bytes before any timing
            want = bytes(_STORE.serialize_cdr(build(k * 1e-3, k), msgtype))
            if encode(k * _NS // 1000, k) != want:
                msg = f'{name}: the encoder and rosbags differ at k={k}'
                raise RuntimeError(msg)
        slow = float(np.median(_time(lambda k, b=build, m=msgtype: ser(b(k * 1e-3, k), m),
                                     count)))
        fast = float(np.median(_time(lambda k, e=encode: e(k * _NS // 1000, k), count)))
        tick_rosbags += per_tick * slow
        tick_encoder += per_tick * fast
        rows += [
            {'name': f'cdr {name} rosbags build+serialize', 'value': slow, 'unit': 'us'},
            {'name': f'cdr {name} encoder', 'value': fast, 'unit': 'us'},
            {'name': f'cdr {name} ratio rosbags/encoder', 'value': slow / fast, 'unit': 'x'},
        ]
    rows += [
        {'name': 'cdr tick (11 msgs) rosbags', 'value': tick_rosbags, 'unit': 'us'},
        {'name': 'cdr tick (11 msgs) encoder', 'value': tick_encoder, 'unit': 'us'},
        {'name': 'cdr tick ratio rosbags/encoder', 'value': tick_rosbags / tick_encoder,
         'unit': 'x'},
    ]
    return rows
