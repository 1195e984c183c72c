"""The report tells messages the recorder lost (sequence gaps) from periods the cycle missed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from biped_balance.recording import BagWriter, JointStateEncoder, Vector3LikeEncoder
from biped_balance.report.document import build_report
from biped_balance.report.series import load_series, sequence_gaps
from biped_common.joints import JOINT_NAMES
from biped_common.messages import json_string, rosbags_types

N = 400
PERIOD_NS = 1_000_000


def _write(path, records, *, sequenced=True, extra_cop=()):
    """A bag of joint_states and cop at 1 kHz: one message pair per (tick, seq) record.

    `extra_cop`: ticks where cop alone is dropped (joint_states kept).
    """
    from rosbags.typesys import Stores, get_typestore

    types = rosbags_types(get_typestore(Stores.ROS2_JAZZY))
    joints = JointStateEncoder(JOINT_NAMES, 6, 6, 6)
    point = Vector3LikeEncoder('base_footprint')
    with BagWriter(path, custom_data={'biped_balance.run_info': json.dumps(
            {'publish_rate_hz': 1000.0})}) as bag:
        bag.write('run_info', json_string(types, {'publish_rate_hz': 1000.0}), 0)
        for tick, seq in records:
            ns = 10**9 + tick * PERIOD_NS
            items = [('joint_states', joints.encode(ns, [0.0] * 6, [0.0] * 6, [0.0] * 6))]
            if tick not in extra_cop:
                items.append(('cop', point.encode(ns, 0.01, 0.0)))
            bag.write_many(ns, items, seq if sequenced else 0)
    return path


def test_a_whole_recording_has_no_loss_and_no_missed_period(tmp_path):
    run = load_series(_write(tmp_path / 'bag', [(k, k + 1) for k in range(N)]))
    for topic in ('joint_states', 'cop'):
        v = run.integrity[topic]
        assert v['sequenced'] == 1.0
        assert (v['lost'], v['seq_gaps'], v['missed_gaps'], v['gaps']) == (0, 0, 0, 0), topic


def test_a_dropped_message_is_a_sequence_gap(tmp_path):
    # the recorder lost records 51..53 (ticks 50..52): the stamps skip too
    records = [(k, k + 1) for k in range(N) if k not in (50, 51, 52)]
    run = load_series(_write(tmp_path / 'bag', records, extra_cop=(200,)))
    js = run.integrity['joint_states']
    assert (js['seq_gaps'], js['lost'], js['missed_gaps'], js['missed_periods']) == (1, 3, 0, 0)
    assert (js['gaps'], js['missing']) == (1, 3)       # what the stamps alone said
    cop = run.integrity['cop']
    assert (cop['seq_gaps'], cop['lost'], cop['missed_gaps']) == (2, 4, 0)


def test_a_missed_period_with_a_contiguous_sequence_is_no_loss(tmp_path):
    # the cycle missed the periods of ticks 100 and 300..301: its records stay contiguous
    ticks = [k for k in range(N) if k not in (100, 300, 301)]
    run = load_series(_write(tmp_path / 'bag', [(t, i + 1) for i, t in enumerate(ticks)]))
    for topic in ('joint_states', 'cop'):
        v = run.integrity[topic]
        assert (v['lost'], v['seq_gaps']) == (0, 0), topic
        assert (v['missed_gaps'], v['missed_periods']) == (2, 3), topic
        assert (v['gaps'], v['missing']) == (2, 3), topic   # the stamps cannot tell


def test_the_sequence_wraps_at_2_to_the_32(tmp_path):
    start = 2**32 - 150
    records = [(k, start + k) for k in range(N) if k != 250]      # one lost after the wrap
    run = load_series(_write(tmp_path / 'bag', records))
    v = run.integrity['joint_states']
    assert (v['lost'], v['seq_gaps'], v['missed_gaps'], v['out_of_order']) == (1, 1, 0, 0)


def test_sequence_gaps_directly():
    t = np.arange(10) * 1e-3
    seq = np.arange(10, dtype=np.uint32) + 1
    assert sequence_gaps(t, np.zeros(10, np.uint32)) == {'sequenced': 0.0}
    g = sequence_gaps(t, seq, 1e-3)
    assert (g['lost'], g['missed_gaps'], g['out_of_order']) == (0, 0, 0)
    g = sequence_gaps(np.delete(t, 4), np.delete(seq, 4), 1e-3)
    assert (g['lost'], g['seq_gaps'], g['missed_gaps']) == (1, 1, 0)
    # a decimated publish rate: every 3rd record, the expected step is 3
    g = sequence_gaps(t[::3], seq[::3], 3e-3)
    assert (g['lost'], g['missed_gaps']) == (0, 0)
    g = sequence_gaps(t[:5], np.array([1, 2, 2, 3, 4], np.uint32), 1e-3)
    assert g['out_of_order'] == 1


def test_report_md_says_lost_and_missed(tmp_path):
    ticks = [k for k in range(N) if k != 100]                    # one missed period
    records = [(t, i + 1) for i, t in enumerate(ticks) if i != 200]   # one lost record
    summary = build_report([_write(tmp_path / 'bag', records)], tmp_path / 'out',
                           progress=False, warn=lambda _: None)
    v = summary['runs'][0]['integrity']['joint_states']
    assert (v['lost'], v['missed_periods']) == (1, 1)
    text = (tmp_path / 'out' / 'report.md').read_text()
    assert '2 lost by the sequences, all topics; the cycle missed 1 periods' in text
    assert '| joint_states | 398 | 1 (1) | 2 | 1, 1 |' in text


@pytest.mark.parametrize('sequenced', [False])
def test_a_bag_without_sequences_falls_back_to_stamp_gaps(tmp_path, sequenced):
    ticks = [k for k in range(N) if k != 100]
    bag = _write(tmp_path / 'bag', [(t, i + 1) for i, t in enumerate(ticks)],
                 sequenced=sequenced)
    run = load_series(bag)
    v = run.integrity['joint_states']
    assert v['sequenced'] == 0.0 and 'lost' not in v
    assert (v['gaps'], v['missing']) == (1, 1)
    build_report([bag], tmp_path / 'out', progress=False, warn=lambda _: None)
    text = (tmp_path / 'out' / 'report.md').read_text()
    assert 'by the stamps' in text and 'carries no message sequences' in text
