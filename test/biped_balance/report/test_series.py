"""Series extracted from bags: equal to what was written; sqlite3 like MCAP; bad bags named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biped_balance.report.bagio import BagError, open_bag
from biped_balance.report.series import find_namespace, load_series


def test_series_equal_the_written_run(mcap_bag, short_run):
    run = load_series(mcap_bag)
    t = short_run.times_s()
    np.testing.assert_allclose(run.joint_t_s, t, rtol=0, atol=1e-12)  # ns stamps
    np.testing.assert_allclose(run.ankle_pitch_rad(), short_run.ankle_pitch_rad(t), atol=1e-15)
    np.testing.assert_allclose(run.joint('right_ankle_pitch'), short_run.ankle_pitch_rad(t),
                               atol=1e-15)
    np.testing.assert_allclose(run.cop_t_s, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.cop_x_m, short_run.cop_x_m(t), atol=1e-15)
    np.testing.assert_allclose(run.ground_pitch_rad, short_run.ground_pitch_rad(t))
    assert run.command_t_s.size == t.size and run.foot_t_s['left'].size == t.size
    assert [(s[0], s[1]) for s in run.states] == [(0.0, 'hold'), (1.0, 'balance')]
    assert run.run_info_source == 'topic' and run.run_info['scenario'] == 'synthetic'
    assert run.diagnostics_count == 6 and run.diagnostics_worst == 0
    assert run.message_count == 14409 and not run.truncated and run.time_origin_s == 0.0


def test_sqlite3_bag_reads_like_the_mcap_one(make_bag, mcap_bag):
    sqlite = load_series(make_bag('short_sqlite', storage='sqlite3'))
    mcap = load_series(mcap_bag)
    assert open_bag(sqlite.path).storage == 'sqlite3'
    for f in dataclasses.fields(mcap):
        a, b = getattr(mcap, f.name), getattr(sqlite, f.name)
        if f.name in ('path', 'name', 'starting_time_ns'):
            continue
        if f.name == 'integrity':   # the indexed MCAP read adds the unplotted 1 kHz topics
            assert b and {k: a[k] for k in b} == b
            continue
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        elif isinstance(a, dict) and a and isinstance(next(iter(a.values())), np.ndarray):
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f.name)
        else:
            assert a == b, f.name


def test_namespaced_topics_are_found(make_bag, short_run):
    bag = make_bag('ns', namespace='robot1')
    opened = open_bag(bag)
    assert '/robot1/joint_states' in opened.topics and '/diagnostics' in opened.topics
    assert find_namespace(opened.topics) == 'robot1'
    run = load_series(bag)
    assert run.namespace == 'robot1' and run.joint_t_s.size == short_run.times_s().size
    with pytest.raises(BagError, match=r'no topic /other/joint_states'):
        load_series(bag, namespace='other')


def test_epoch_stamps_are_made_relative_to_the_first_sample(make_bag, short_run):
    run = load_series(make_bag('live', dataclasses.replace(short_run,
                                                           time_offset_s=1.7e9 + 0.25)))
    assert run.time_origin_s == pytest.approx(1.7e9 + 0.25)
    assert run.joint_t_s[0] == 0.0
    assert run.states[1][0] == pytest.approx(1.0, abs=1e-6)


def test_run_info_from_metadata_when_the_topic_is_absent(make_bag):
    run = load_series(make_bag('meta_only', run_info_topic=False))
    assert run.run_info_source == 'metadata' and run.run_info['law'] == 'gc-cop'


def test_a_plain_recording_has_no_run_info(make_bag):
    run = load_series(make_bag('plain', run_info_topic=False, run_info_metadata=False))
    assert run.run_info is None and run.run_info_source == ''


@pytest.mark.parametrize('missing', ['joint_states', 'cop'])
def test_a_missing_topic_names_the_topic_and_the_bag(make_bag, missing):
    from biped_common.messages import TOPICS

    bag = make_bag('partial', topics=[t.name for t in TOPICS if t.name != missing])
    with pytest.raises(BagError, match=rf'{bag}: the bag has no topic /{missing}\b'):
        load_series(bag)


def test_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        open_bag(tmp_path / 'nowhere')
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagError, match='is not a rosbag2 bag'):
        open_bag(empty)
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='is not a bag'):
        open_bag(tmp_path / 'notes.txt')
    fake = tmp_path / 'fake'
    fake.mkdir()
    (fake / 'fake_0.mcap').write_bytes(b'hello, not an mcap')
    with pytest.raises(BagError, match=r'not a readable bag.*not an MCAP file'):
        open_bag(fake)
