"""Whole topics read as arrays from an indexed MCAP bag equal the message-by-message read."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_balance.report import bagio
from biped_balance.report.bagio import open_bag
from biped_balance.report.cdr import decode_joint_state_rows
from biped_balance.report.indexed import IndexedMcap, McapIndexError
from biped_balance.report.series import load_series, series_of_bag, stamp_gaps

FIELDS = ('joint_t_s', 'joint_position_rad', 'joint_effort_nm', 'cop_t_s', 'cop_x_m',
          'cop_y_m', 'command_t_s', 'command_effort_nm', 'ground_t_s', 'ground_roll_rad',
          'ground_pitch_rad', 'push_t_s', 'push_n')


def _per_message(path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(bagio, '_indexed_files', lambda _path: [])
        bag = open_bag(path)
        assert not bag.indexed
        return series_of_bag(bag)


def test_the_indexed_read_equals_the_message_by_message_one(mcap_bag, monkeypatch):
    bag = open_bag(mcap_bag)
    assert bag.indexed
    fast = series_of_bag(bag)
    slow = _per_message(mcap_bag, monkeypatch)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), name)
    for foot in ('left', 'right'):
        np.testing.assert_array_equal(fast.foot_force_z_n[foot], slow.foot_force_z_n[foot])
        np.testing.assert_array_equal(fast.foot_t_s[foot], slow.foot_t_s[foot])
    assert fast.states == slow.states
    assert fast.run_info == slow.run_info
    assert fast.diagnostics_count == slow.diagnostics_count
    assert fast.message_count == slow.message_count
    assert fast.joint_t_s.size > 100


def test_integrity_counts_every_read_topic_and_no_gap_in_a_whole_bag(mcap_bag, monkeypatch):
    fast = load_series(mcap_bag)
    slow = _per_message(mcap_bag, monkeypatch)
    assert {'joint_states', 'cop', 'left_foot/wrench'} <= set(slow.integrity)
    # the indexed read also reads the 1 kHz topics the report does not plot, for stamps
    assert set(slow.integrity) <= set(fast.integrity)
    for topic, v in slow.integrity.items():
        assert fast.integrity[topic] == v, topic
        assert v['gaps'] == 0 and v['missing'] == 0, topic


def test_stamp_gaps_counts_the_periods_a_gap_skips():
    t = np.arange(100) * 1e-3
    t = np.delete(t, [10, 11, 12, 50])          # 3 lost in one gap, 1 in another
    g = stamp_gaps(t, 1e-3)
    assert (g['messages'], g['gaps'], g['missing']) == (96, 2, 4)
    assert g['max_gap_s'] == pytest.approx(4e-3)
    assert stamp_gaps(t)['missing'] == 4       # period from the median step
    assert stamp_gaps(np.arange(10) * 1e-3, 1e-3)['gaps'] == 0


def test_compressed_and_cut_files_are_not_indexed(zstd_bag, mcap_bag, tmp_path):
    with pytest.raises(McapIndexError, match='compressed'):
        IndexedMcap(next(zstd_bag.glob('*.mcap')))
    assert not open_bag(zstd_bag).indexed
    data = next(mcap_bag.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(McapIndexError):
        IndexedMcap(cut)


def test_an_index_pointing_at_other_records_is_refused(mcap_bag, tmp_path):
    path = next(mcap_bag.glob('*.mcap'))
    indexed = IndexedMcap(path)
    cid = next(iter(indexed.topics))
    _, at = indexed.record_offsets(cid)
    data = bytearray(path.read_bytes())
    data[int(at[0])] = 0x01                     # the first message's opcode: a header record
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    with pytest.raises(McapIndexError, match='another kind'):
        list(IndexedMcap(bad).batches({indexed.topics[cid][0]}))


def test_joint_states_of_different_layouts_are_left_to_the_per_message_path():
    from biped_balance.report.bagio import typestore
    from biped_common.messages import rosbags_types

    ts = typestore()
    types = rosbags_types(ts)
    js, header, stamp = (ts.types[n] for n in ('sensor_msgs/msg/JointState',
                                               'std_msgs/msg/Header',
                                               'builtin_interfaces/msg/Time'))
    del types

    def raw(names, k):
        m = js(header=header(stamp=stamp(sec=3, nanosec=7), frame_id=''), name=names,
               position=np.arange(k, dtype=float), velocity=np.zeros(0),
               effort=-np.arange(k, dtype=float))
        return bytes(ts.serialize_cdr(m, 'sensor_msgs/msg/JointState'))

    a, b = raw(['ab', 'c'], 2), raw(['xy', 'c'], 2)   # same length, other names
    assert len(a) == len(b)
    rows = np.frombuffer(a + b, np.uint8).reshape(2, -1)
    assert decode_joint_state_rows(rows) is None
    one = decode_joint_state_rows(np.frombuffer(a + a, np.uint8).reshape(2, -1))
    assert one is not None and one.names == ('ab', 'c')
    np.testing.assert_array_equal(one.effort, [[0.0, -1.0]] * 2)
    assert one.velocity.shape == (2, 0)
    np.testing.assert_array_equal(one.stamp_s, [3 + 7e-9] * 2)


def test_margin_rows_decoded_at_once_equal_the_per_message_decode():
    from balance_controller.control_law.constrained import MARGIN_LABELS
    from biped_balance.report.accumulate import SeriesAccumulator
    from biped_balance.report.bagio import typestore
    from biped_balance.report.run_series import RunSeries
    from biped_common.messages import float64_multi_array, rosbags_types

    ts = typestore()
    types = rosbags_types(ts)
    kind = 'std_msgs/msg/Float64MultiArray'
    values = [(0.01 * k, -2.5, math.nan, float(k % 2), 0.06, 1e-3 * k, 3.0, 0.0)
              for k in range(5)]
    raws = [bytes(ts.serialize_cdr(float64_multi_array(types, MARGIN_LABELS, v), kind))
            for v in values]
    rows = np.frombuffer(b''.join(raws), np.uint8).reshape(len(raws), -1)
    log_ns = np.arange(5, dtype=np.int64) * 10_000_000 + 1_000_000_000

    def deserialize(raw, msgtype):
        return ts.deserialize_cdr(raw, msgtype)

    bulk, each = SeriesAccumulator(), SeriesAccumulator()
    assert bulk.add_margin_rows(rows, log_ns, kind, deserialize)
    out = RunSeries(path='x', name='x', namespace='')
    for raw, ns in zip(raws, log_ns.tolist(), strict=True):
        each.decode('balance/margin', kind, raw, ns, out, deserialize)
    assert bulk.margin_labels == each.margin_labels == MARGIN_LABELS
    np.testing.assert_array_equal(bulk.margin_rows[0], np.asarray(each.margin, dtype=float))
    # another layout in the same batch (a label changed, same length): not taken in bulk
    other = bytes(ts.serialize_cdr(float64_multi_array(
        types, [MARGIN_LABELS[0][::-1], *MARGIN_LABELS[1:]], values[0]), kind))
    mixed = np.frombuffer(raws[0] + other, np.uint8).reshape(2, -1)
    assert not SeriesAccumulator().add_margin_rows(mixed, log_ns[:2], kind, deserialize)
