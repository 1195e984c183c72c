"""The fast CDR encoders give exactly rosbags' serialize_cdr bytes of the lead's builders."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from balance_controller.messages import (
    float64_multi_array,
    joint_state,
    point_stamped,
    rosbags_types,
    vector3_stamped,
    wrench_stamped,
)
from balance_controller.model.joints import CELL_NAMES, JOINT_NAMES
from biped_balance.recording import (
    Float64MultiArrayEncoder,
    JointStateEncoder,
    Vector3LikeEncoder,
    WrenchStampedEncoder,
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


@given(labels=st.lists(st.text(alphabet='abc_xyz', max_size=17), min_size=1, max_size=9),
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


def test_unsupported_joint_state_layout_refused() -> None:
    with pytest.raises(ValueError, match='unsupported array lengths'):
        JointStateEncoder(JOINT_NAMES, 0, 6, 0)
