"""Message conversion: one function fills rosbags and rclpy classes with the same bytes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from balance_controller.cop_estimator import CopEstimator
from biped_common.messages import (
    DIAG_WARN,
    TOPICS,
    DiagnosticData,
    bag_topic_name,
    cop_points,
    diagnostic_array,
    float64_multi_array,
    joint_state,
    json_string,
    read_diagnostics,
    read_float64_multi_array,
    read_joint_state,
    read_json_string,
    read_point,
    read_vector3,
    read_wrench,
    rosbags_types,
    split_stamp,
    vector3_stamped,
    wrench_stamped,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
BAG = rosbags_types(TYPESTORE)
NAMES = ('left_ankle_roll', 'right_ankle_roll', 'left_ankle_pitch')


def samples(types):
    """(msgtype, message) of every builder, with awkward values (NaN, negative, big)."""
    estimate = CopEstimator().update(12.000_000_5, (20.0, 0.1, -0.2), (1.0, 0.0, 0.0))
    whole, left, right = cop_points(types, estimate)
    return [
        ('sensor_msgs/msg/JointState',
         joint_state(types, 1.25, NAMES, (0.1, -0.2, 3.0), (0.0, 1e300, -0.5), (1, 2, 3))),
        ('geometry_msgs/msg/WrenchStamped',
         wrench_stamped(types, 2.0, 'left_sole', (0.0, 0.0, 19.6), (0.01, -0.02, 0.0))),
        ('std_msgs/msg/Float64MultiArray',
         float64_multi_array(types, ('a', 'b'), (1.5, -2.5))),
        ('geometry_msgs/msg/PointStamped', whole),
        ('geometry_msgs/msg/PointStamped', left),
        ('geometry_msgs/msg/PointStamped', right),
        ('geometry_msgs/msg/Vector3Stamped',
         vector3_stamped(types, 3.5, 'base_footprint', 0.0, -0.11)),
        ('diagnostic_msgs/msg/DiagnosticArray',
         diagnostic_array(types, 4.0, [DiagnosticData('bridge', DIAG_WARN, 'late frames', 'can0',
                                                      (('cycles', 10), ('p99_us', 80.5),
                                                       ('x', math.nan)))])),
        ('std_msgs/msg/String', json_string(types, {'state': 'hold', 't': math.inf})),
    ]


def test_split_stamp_rounds_and_carries():
    assert split_stamp(1.25) == (1, 250_000_000)
    assert split_stamp(0.999_999_999_9) == (1, 0)
    assert split_stamp(-0.5) == (-1, 500_000_000)
    with pytest.raises(ValueError, match='finite'):
        split_stamp(math.nan)


def test_rosbags_messages_serialise_and_read_back():
    out = {}
    for msgtype, message in samples(BAG):
        raw = TYPESTORE.serialize_cdr(message, msgtype)
        out.setdefault(msgtype, []).append(TYPESTORE.deserialize_cdr(raw, msgtype))
    js = read_joint_state(out['sensor_msgs/msg/JointState'][0])
    assert js.stamp_s == 1.25 and js.name == NAMES
    assert js.position == (0.1, -0.2, 3.0) and js.effort == (1.0, 2.0, 3.0)
    assert read_wrench(out['geometry_msgs/msg/WrenchStamped'][0]) == (
        2.0, 'left_sole', (0.0, 0.0, 19.6), (0.01, -0.02, 0.0))
    assert read_float64_multi_array(out['std_msgs/msg/Float64MultiArray'][0]) == (
        ('a', 'b'), (1.5, -2.5))
    whole, left, right = out['geometry_msgs/msg/PointStamped']
    t, frame, (x, y, _) = read_point(whole)
    assert frame == 'base_footprint' and t == pytest.approx(12.000_000_5, abs=1e-9)
    assert math.isfinite(x) and math.isfinite(y)
    assert read_point(left)[1] == 'left_sole' and math.isfinite(read_point(left)[2][0])
    # the right foot carries 1 N < min_foot_force_n: its CoP is not trusted -> NaN
    assert read_point(right)[1] == 'right_sole' and math.isnan(read_point(right)[2][0])
    assert read_vector3(out['geometry_msgs/msg/Vector3Stamped'][0]) == (
        3.5, 'base_footprint', (0.0, -0.11, 0.0))
    t, (status,) = read_diagnostics(out['diagnostic_msgs/msg/DiagnosticArray'][0])
    assert (t, status.level, status.name, status.hardware_id) == (4.0, DIAG_WARN, 'bridge', 'can0')
    assert dict(status.values) == {'cycles': '10', 'p99_us': '80.5', 'x': 'nan'}
    assert read_json_string(out['std_msgs/msg/String'][0]) == {'state': 'hold', 't': None}


def test_read_json_string_refuses_text():
    with pytest.raises(ValueError, match='does not hold JSON'):
        read_json_string(BAG.String(data='hello'))


def test_topic_table_types_exist_in_jazzy_and_names_are_relative():
    for topic in TOPICS:
        assert topic.msgtype in TYPESTORE.types, topic
        assert topic.name == '/diagnostics' or not topic.name.startswith('/')
    assert bag_topic_name('cop') == '/cop'
    assert bag_topic_name('cop', '/robot1/') == '/robot1/cop'
    assert bag_topic_name('/diagnostics', 'robot1') == '/diagnostics'


def test_rclpy_classes_give_the_same_bytes_as_rosbags():
    serialization = pytest.importorskip('rclpy.serialization')
    from biped_common.messages import ros_types

    ros = ros_types()
    for (msgtype, bag_msg), (_, ros_msg) in zip(samples(BAG), samples(ros), strict=True):
        # Fast CDR leaves alignment padding uninitialised: compare what the bytes hold by
        # reading rclpy's bytes with rosbags and writing them again (rosbags pads with 0).
        from_ros = TYPESTORE.deserialize_cdr(serialization.serialize_message(ros_msg), msgtype)
        again = bytes(TYPESTORE.serialize_cdr(from_ros, msgtype))
        assert again == bytes(TYPESTORE.serialize_cdr(bag_msg, msgtype)), msgtype


def test_float_arrays_are_the_backends_own_kinds():
    msg = joint_state(BAG, 0.0, ('a',), (1.0,))
    assert isinstance(msg.position, np.ndarray) and msg.position.dtype == np.float64
    assert len(msg.velocity) == 0


def test_stamps_outside_int32_seconds_are_refused_naming_the_stamp():
    with pytest.raises(ValueError, match='int32'):
        split_stamp(5e9)
    with pytest.raises(ValueError, match='int32'):
        split_stamp(-3e9)


def test_an_epoch_stamp_copied_through_nanoseconds_is_exact():
    from biped_common.messages import stamp_ns, time_ns

    t = BAG.Time(sec=1_700_000_000, nanosec=7_777_777)
    again = stamp_ns(BAG, time_ns(t))
    assert (again.sec, again.nanosec) == (1_700_000_000, 7_777_777)


@pytest.mark.parametrize('level', [255, -1, 2.0, True])
def test_diagnostic_levels_outside_the_four_are_refused(level):
    with pytest.raises(ValueError, match='level must be'):
        DiagnosticData('x', level, 'm')


def test_multi_array_is_one_vector_dimension_carrying_the_labels():
    msg = float64_multi_array(BAG, ('a', 'b', 'c'), (1.0, 2.0, 3.0))
    (dim,) = msg.layout.dim
    assert (dim.size, dim.stride, dim.label) == (3, 3, 'a,b,c')
    with pytest.raises(ValueError, match='2 labels for 3 values'):
        float64_multi_array(BAG, ('a', 'b'), (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match='commas'):
        float64_multi_array(BAG, ('a,b',), (1.0,))


def test_read_json_string_refuses_nan_like_the_writer():
    with pytest.raises(ValueError, match='NaN'):
        read_json_string(BAG.String(data='{"t": NaN}'))
