"""The fast CDR encoders give exactly rosbags' serialize_cdr bytes of the lead's builders."""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    FieldsEncoder,
    Float64MultiArrayEncoder,
    JointStateEncoder,
    Vector3LikeEncoder,
    WrenchStampedEncoder,
    float64_multi_array,
    float64_multi_array_from,
    joint_state,
    joint_state_from,
    point_stamped,
    rosbags_types,
    stamp_ns_of,
    vector3_stamped,
    wrench_stamped,
    wrench_stamped_from,
)

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = rosbags_types(STORE)

floats = st.floats(allow_nan=False, width=64)
stamps = st.integers(min_value=0, max_value=2**30 * 10**9)
frames = st.text(alphabet='abcdefghij_/', max_size=12)


def ser(msg, msgtype):
    return bytes(STORE.serialize_cdr(msg, msgtype))


@pytest.mark.parametrize('lengths', [(6, 6, 6), (6, 0, 6), (0, 0, 6), (6, 6, 0)])
@given(ns=stamps, frame=frames, data=st.data())
def test_joint_state(lengths, ns, frame, data) -> None:
    values = [data.draw(st.lists(floats, min_size=n, max_size=n)) for n in lengths]
    enc = JointStateEncoder(JOINT_NAMES, *lengths, frame_id=frame)
    ref = ser(joint_state(TYPES, ns * 1e-9, JOINT_NAMES, *values, frame_id=frame),
              'sensor_msgs/msg/JointState')
    # the builder rounds seconds to ns: compare at the stamp it keeps
    sec, nsec = divmod(round(ns * 1e-9 * 1e9), 10**9)
    assert enc.encode(sec * 10**9 + nsec, *values) == ref


@given(ns=stamps, frame=frames, force=st.lists(floats, min_size=3, max_size=3),
       torque=st.lists(floats, min_size=3, max_size=3))
def test_wrench(ns, frame, force, torque) -> None:
    ref = ser(wrench_stamped(TYPES, ns * 1e-9, frame, force, torque),
              'geometry_msgs/msg/WrenchStamped')
    assert WrenchStampedEncoder(frame).encode(round(ns * 1e-9 * 1e9), force, torque) == ref


@given(ns=stamps, frame=frames, xyz=st.lists(floats, min_size=3, max_size=3))
def test_point_and_vector(ns, frame, xyz) -> None:
    enc = Vector3LikeEncoder(frame)
    stamp = round(ns * 1e-9 * 1e9)
    assert enc.encode(stamp, *xyz) == ser(point_stamped(TYPES, ns * 1e-9, frame, *xyz),
                                          'geometry_msgs/msg/PointStamped')
    assert enc.encode(stamp, *xyz) == ser(vector3_stamped(TYPES, ns * 1e-9, frame, *xyz),
                                          'geometry_msgs/msg/Vector3Stamped')


@given(labels=st.lists(st.text(alphabet='abc_xyz', min_size=1, max_size=17), min_size=1,
                       max_size=9),
       data=st.data())
def test_float64_multi_array(labels, data) -> None:
    values = data.draw(st.lists(floats, min_size=len(labels), max_size=len(labels)))
    ref = ser(float64_multi_array(TYPES, labels, values), 'std_msgs/msg/Float64MultiArray')
    assert Float64MultiArrayEncoder(labels).encode(values) == ref


def test_nan_is_kept_bit_for_bit() -> None:
    """Untrusted CoPs are NaN in the bag, as the builders make them."""
    enc = Vector3LikeEncoder('base_footprint')
    ref = ser(point_stamped(TYPES, 1.0, 'base_footprint', math.nan, math.nan),
              'geometry_msgs/msg/PointStamped')
    assert enc.encode(10**9, math.nan, math.nan, 0.0) == ref
    cells = Float64MultiArrayEncoder(CELL_NAMES)
    assert cells.encode([math.nan] * 8) == ser(
        float64_multi_array(TYPES, CELL_NAMES, [math.nan] * 8), 'std_msgs/msg/Float64MultiArray')


def test_comma_in_a_label_refused() -> None:
    with pytest.raises(ValueError, match='commas'):
        Float64MultiArrayEncoder(['a,b'])


def test_unsupported_joint_state_layout_refused() -> None:
    with pytest.raises(ValueError, match='unsupported array lengths'):
        JointStateEncoder(JOINT_NAMES, 0, 6, 0)


stamps_s = st.floats(min_value=0.0, max_value=2.0**31 - 1.0)


@given(t=stamps_s, frame=frames, data=st.data())
def test_fields_encoder_is_the_builders_serialised(t, frame, data) -> None:
    """FieldsEncoder(x) == serialize_cdr(*_from(x)): same stamp rounding, same layout."""
    def vec(n: int) -> tuple[float, ...]:
        return tuple(data.draw(st.lists(floats, min_size=n, max_size=n)))

    enc = FieldsEncoder()
    js = SimpleNamespace(stamp_s=t, frame_id=frame, name=JOINT_NAMES, position=vec(6),
                         velocity=vec(6), effort=vec(6))
    wr = SimpleNamespace(stamp_s=t, frame_id=frame, force=vec(3), torque=vec(3))
    cells = SimpleNamespace(labels=CELL_NAMES, data=vec(8))
    assert enc.joint_state(js) == ser(joint_state_from(TYPES, js), 'sensor_msgs/msg/JointState')
    assert enc.wrench_stamped(wr) == ser(wrench_stamped_from(TYPES, wr),
                                         'geometry_msgs/msg/WrenchStamped')
    assert enc.float64_multi_array(cells) == ser(float64_multi_array_from(TYPES, cells),
                                                 'std_msgs/msg/Float64MultiArray')


def test_fields_encoder_follows_a_changed_layout_and_bounds_its_cache() -> None:
    enc = FieldsEncoder()
    for k in range(3 * FieldsEncoder.MAX_LAYOUTS):
        frame = f'frame{k}'
        wr = SimpleNamespace(stamp_s=1.5, frame_id=frame, force=(1.0, 2.0, 3.0),
                             torque=(4.0, 5.0, 6.0))
        assert enc.wrench_stamped(wr) == ser(wrench_stamped_from(TYPES, wr),
                                             'geometry_msgs/msg/WrenchStamped')
        assert 1 <= enc.layouts_kept()['WrenchStamped'] <= FieldsEncoder.MAX_LAYOUTS
    names = JOINT_NAMES[:2]
    js = SimpleNamespace(stamp_s=2.0, frame_id='', name=list(names), position=(0.1, 0.2),
                         velocity=(0.3, 0.4), effort=(0.5, 0.6))
    assert enc.joint_state(js) == ser(joint_state_from(TYPES, js), 'sensor_msgs/msg/JointState')


def test_fields_encoder_refuses_what_the_builders_refuse() -> None:
    enc = FieldsEncoder()
    for t in (math.nan, math.inf):
        wr = SimpleNamespace(stamp_s=t, frame_id='x', force=(0.0,) * 3, torque=(0.0,) * 3)
        with pytest.raises(ValueError, match='finite'):
            enc.wrench_stamped(wr)
    with pytest.raises(ValueError, match='commas'):
        enc.float64_multi_array(SimpleNamespace(labels=('a,b',), data=(1.0,)))
    with pytest.raises(struct.error):  # 8 labels, 7 values
        enc.float64_multi_array(SimpleNamespace(labels=CELL_NAMES, data=(1.0,) * 7))
    with pytest.raises(struct.error):  # beyond builtin_interfaces/Time's int32 seconds
        enc.wrench_stamped(SimpleNamespace(stamp_s=2.0**31, frame_id='x', force=(0.0,) * 3,
                                           torque=(0.0,) * 3))


def test_stamp_ns_of_rounds_to_the_nearest_ns_and_refuses_non_finite() -> None:
    assert stamp_ns_of(1.0000000004) == 1_000_000_000
    assert stamp_ns_of(1.0000000006) == 1_000_000_001
    with pytest.raises(ValueError, match='finite'):
        stamp_ns_of(math.nan)


@given(t=st.floats(min_value=0.0, max_value=1e6), data=st.data())
def test_cycle_encoders_each_topic_is_rosbags_bytes(t, data) -> None:
    """Every message CycleEncoders makes, against serialize_cdr of the builders' message."""
    from biped_common.messages.cdr import CycleEncoders
    from biped_common.messages.topics import BASE_FRAME, LEFT_SOLE_FRAME, RIGHT_SOLE_FRAME

    def vec(n: int) -> list[float]:
        return data.draw(st.lists(floats, min_size=n, max_size=n))

    enc = CycleEncoders(JOINT_NAMES, CELL_NAMES)
    ns = stamp_ns_of(t)
    s = ns * 1e-9
    q, v, e, f, m, c = vec(6), vec(6), vec(6), vec(3), vec(3), vec(8)
    x, y = vec(2)
    js, wr = 'sensor_msgs/msg/JointState', 'geometry_msgs/msg/WrenchStamped'
    pt = 'geometry_msgs/msg/PointStamped'
    assert enc.joint_states.encode(ns, q, v, e) == ser(
        joint_state(TYPES, s, JOINT_NAMES, q, v, e), js)
    assert enc.joint_commands.encode(ns, (), (), e) == ser(
        joint_state(TYPES, s, JOINT_NAMES, effort=e), js)
    assert enc.truth_joint_states.encode(ns, q, v) == ser(
        joint_state(TYPES, s, JOINT_NAMES, q, v), js)
    assert enc.left_wrench.encode(ns, f, m) == ser(
        wrench_stamped(TYPES, s, LEFT_SOLE_FRAME, f, m), wr)
    assert enc.right_wrench.encode(ns, f, m) == ser(
        wrench_stamped(TYPES, s, RIGHT_SOLE_FRAME, f, m), wr)
    assert enc.load_cells.encode(c) == ser(float64_multi_array(TYPES, CELL_NAMES, c),
                                           'std_msgs/msg/Float64MultiArray')
    for point, frame in ((enc.base_cop, BASE_FRAME), (enc.left_cop, LEFT_SOLE_FRAME),
                         (enc.right_cop, RIGHT_SOLE_FRAME)):
        assert point.encode(ns, x, y, 0.0) == ser(point_stamped(TYPES, s, frame, x, y), pt)
    assert enc.base_cop.encode(ns, x, y, f[0]) == ser(
        vector3_stamped(TYPES, s, BASE_FRAME, x, y, f[0]), 'geometry_msgs/msg/Vector3Stamped')
