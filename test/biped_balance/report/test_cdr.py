"""Bulk decoding of fixed-layout messages equals rosbags' deserialisation + the readers."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from biped_balance.report.bagio import typestore
from biped_balance.report.cdr import decode_stamped
from biped_common.messages import (
    point_stamped,
    read_point,
    read_vector3,
    read_wrench,
    rosbags_types,
    vector3_stamped,
    wrench_stamped,
)

TS = typestore()
TYPES = rosbags_types(TS)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
stamps = st.floats(min_value=0.0, max_value=2e9, allow_nan=False)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@given(st.lists(st.tuples(stamps, floats, floats, floats), min_size=1, max_size=20),
       st.sampled_from(['', 'a', 'base_footprint', 'left_sole', 'x' * 13]))
def test_point_and_vector3_equal_the_readers(rows, frame):
    for build, read, name in ((point_stamped, read_point, 'geometry_msgs/msg/PointStamped'),
                              (vector3_stamped, read_vector3,
                               'geometry_msgs/msg/Vector3Stamped')):
        raws = [TS.serialize_cdr(build(TYPES, t, frame, x, y, z), name) for t, x, y, z in rows]
        t_s, values = decode_stamped(raws, name)
        for i, raw in enumerate(raws):
            stamp, _, xyz = read(TS.deserialize_cdr(raw, name))
            assert t_s[i] == stamp
            assert all(_same(values[i, j], xyz[j]) for j in range(3))


@given(st.lists(st.tuples(stamps, *[floats] * 6), min_size=1, max_size=10))
def test_wrench_equals_the_reader(rows):
    name = 'geometry_msgs/msg/WrenchStamped'
    raws = [TS.serialize_cdr(wrench_stamped(TYPES, r[0], 'right_sole', r[1:4], r[4:7]), name)
            for r in rows]
    t_s, values = decode_stamped(raws, name)
    for i, raw in enumerate(raws):
        stamp, _, force, torque = read_wrench(TS.deserialize_cdr(raw, name))
        assert t_s[i] == stamp
        assert all(_same(a, b) for a, b in zip(values[i], (*force, *torque), strict=True))


def test_mixed_layouts_are_left_to_the_per_message_path():
    name = 'geometry_msgs/msg/PointStamped'
    raws = [TS.serialize_cdr(point_stamped(TYPES, 1.0, f, 0.1, 0.2), name)
            for f in ('a', 'abcdefghij')]
    assert decode_stamped(raws, name) is None
    assert decode_stamped(raws[:1], 'sensor_msgs/msg/JointState') is None
    assert decode_stamped([b'\x01\x00\x00\x00' + raws[0][4:]], name) is None   # big endian
    assert decode_stamped([], name) is None


def test_a_bag_with_mixed_frame_ids_still_reads(tmp_path):
    """Per-message fallback inside load_series: same series as the bulk path."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    from biped_balance.report.series import load_series

    bag = tmp_path / 'mixed'
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    js = w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=TS)
    cop = w.add_connection('/cop', 'geometry_msgs/msg/PointStamped', typestore=TS)
    from biped_common.joints import JOINT_NAMES
    from biped_common.messages import joint_state
    for k in range(4):
        t = k * 0.001
        w.write(js, k, TS.serialize_cdr(joint_state(TYPES, t, JOINT_NAMES, [0.0] * 6),
                                        js.msgtype))
        frame = 'base_footprint' if k % 2 else 'b'
        w.write(cop, k, TS.serialize_cdr(point_stamped(TYPES, t, frame, k, -k), cop.msgtype))
    w.close()
    run = load_series(bag)
    np.testing.assert_array_equal(run.cop_x_m, [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(run.cop_y_m, [0.0, -1.0, -2.0, -3.0])


def test_bulk_batches_and_a_mixed_batch_join_in_order(mcap_bag, monkeypatch, short_run):
    """Batches of a few messages (one of them decoded per message) give the same series."""
    from biped_balance.report import accumulate, bagio
    from biped_balance.report import series as series_module
    from biped_balance.report.series import load_series

    monkeypatch.setattr(bagio, '_indexed_files', lambda _path: [])  # message by message
    whole = load_series(mcap_bag)
    monkeypatch.setattr(series_module, 'BULK_BATCH', 7)
    real = accumulate.decode_stamped
    calls = []

    def flaky(raws, msgtype):
        calls.append(len(raws))
        return None if len(calls) == 3 else real(raws, msgtype)   # one batch falls back

    monkeypatch.setattr(accumulate, 'decode_stamped', flaky)
    batched = load_series(mcap_bag)
    assert len(calls) > 10
    for name in ('cop_t_s', 'cop_x_m', 'cop_y_m', 'ground_t_s', 'ground_pitch_rad', 'push_n'):
        np.testing.assert_array_equal(getattr(batched, name), getattr(whole, name), name)
    for foot in ('left', 'right'):
        np.testing.assert_array_equal(batched.foot_force_z_n[foot], whole.foot_force_z_n[foot])
