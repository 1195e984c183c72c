"""BagWriter: rosbag2 MCAP bags that rosbags reads back, and that survive a crash or a cut."""

from __future__ import annotations

import random
import shutil

import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from biped_balance.recording import (
    STATE_KEY,
    BagWriter,
    Vector3LikeEncoder,
    bag_summary,
    iter_mcap_messages,
    read_messages,
    recover_bag,
)
from biped_common.messages import json_string, point_stamped, read_point, rosbags_types

STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = rosbags_types(STORE)
N = 3000


def _fill(writer: BagWriter, n: int = N) -> None:
    enc = Vector3LikeEncoder('base_footprint')
    writer.write('run_info', json_string(TYPES, {'scenario': 'test'}), 0)
    for k in range(n):
        ns = k * 1_000_000
        writer.write('cop', enc.encode(ns, k * 1e-3, -k * 1e-3, 0.0), ns)          # bytes
        if k % 10 == 0:
            writer.write('mock/truth/cop', point_stamped(TYPES, k * 1e-3, 'base_footprint',
                                                         1.0, 2.0), ns)            # object


def _metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_round_trip_with_rosbags(tmp_path) -> None:
    bag = tmp_path / 'bag'
    with BagWriter(bag, custom_data={'biped_balance.run_info': '{"a": 1}'}) as w:
        _fill(w)
        assert w.message_counts['/cop'] == N
    info = bag_summary(bag)
    assert info['topics'] == {'/run_info': ('std_msgs/msg/String', 1),
                              '/cop': ('geometry_msgs/msg/PointStamped', N),
                              '/mock/truth/cop': ('geometry_msgs/msg/PointStamped', N // 10)}
    assert info['custom_data'] == {'biped_balance.run_info': '{"a": 1}', STATE_KEY: 'closed'}
    meta = _metadata(bag)
    assert meta['storage_identifier'] == 'mcap' and meta['version'] == 9
    latched = next(t for t in meta['topics_with_message_count']
                   if t['topic_metadata']['name'] == '/run_info')
    assert latched['topic_metadata']['offered_qos_profiles'][0]['durability'] == 'transient_local'
    cops = [(ns, read_point(m)) for topic, ns, m in read_messages(bag, ['/cop'])]
    assert [ns for ns, _ in cops] == [k * 1_000_000 for k in range(N)]
    assert cops[7][1] == (0.007, 'base_footprint', (0.007, -0.007, 0.0))


def test_provisional_metadata_while_open(tmp_path) -> None:
    bag = tmp_path / 'bag'
    w = BagWriter(bag, custom_data={'k': 'v'})
    w.open()
    w.add_topics(['cop', 'joint_states'])
    w.write('cop', Vector3LikeEncoder('base_footprint').encode(0, 0.0, 0.0), 0)
    meta = _metadata(bag)
    assert meta['custom_data'][STATE_KEY].startswith('open')
    assert meta['custom_data']['k'] == 'v'
    assert [t['topic_metadata']['name'] for t in meta['topics_with_message_count']] == [
        '/cop', '/joint_states']
    w.close()
    w.close()  # idempotent
    assert _metadata(bag)['custom_data'][STATE_KEY] == 'closed'


def _crashed_bag(tmp_path, n: int = 20 * N):
    """A bag whose writer never closed it (the process died): only flushed chunks exist."""
    bag = tmp_path / 'crashed'
    w = BagWriter(bag, chunk_bytes=16 * 1024)
    w.open()
    _fill(w, n)
    w._writer.storage.bio.flush()  # what the OS has; the pending chunk is lost
    return bag, w


def test_crashed_bag_keeps_flushed_chunks_and_recovers(tmp_path) -> None:
    bag, w = _crashed_bag(tmp_path)
    mcap = bag / 'crashed.mcap'
    with pytest.raises(Exception, match='magic'):  # rosbags needs the footer
        list(read_messages(bag))
    msgs = list(iter_mcap_messages(mcap))
    cops = [m for m in msgs if m.topic == '/cop']
    assert len(cops) > 0.9 * 20 * N  # all but the last (unflushed) 16 KiB chunk
    assert [m.log_time_ns for m in cops] == [k * 1_000_000 for k in range(len(cops))]
    out, n = recover_bag(bag)
    assert n == len(msgs)
    info = bag_summary(out)
    assert info['topics']['/cop'] == ('geometry_msgs/msg/PointStamped', len(cops))
    assert info['custom_data'][STATE_KEY] == 'recovered'
    w._writer.storage.bio.close()


@pytest.mark.parametrize('seed', range(6))
def test_truncated_at_an_arbitrary_byte(tmp_path, seed) -> None:
    bag = tmp_path / 'bag'
    with BagWriter(bag, chunk_bytes=8 * 1024) as w:
        _fill(w)
    mcap = bag / 'bag.mcap'
    data = mcap.read_bytes()
    full = [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(mcap)]
    assert len(full) == 1 + N + N // 10
    cut = random.Random(seed).randrange(9, len(data))
    cut_bag = tmp_path / 'cut'
    shutil.copytree(bag, cut_bag)
    (cut_bag / 'bag.mcap').write_bytes(data[:cut])
    got = [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(cut_bag / 'bag.mcap')]
    assert got == full[:len(got)], 'the messages before the cut, in order, unchanged'
    if cut > len(data) // 2:
        assert len(got) > N // 3
    out, n = recover_bag(cut_bag)
    assert n == len(got)
    with Reader(out) as reader:
        assert reader.message_count == len(got)


def test_exception_in_with_block_still_closes(tmp_path) -> None:
    bag = tmp_path / 'bag'
    with pytest.raises(KeyboardInterrupt), BagWriter(bag) as w:
        _fill(w, 100)
        raise KeyboardInterrupt
    assert bag_summary(bag)['topics']['/cop'][1] == 100


def test_bad_use_refused(tmp_path) -> None:
    bag = tmp_path / 'bag'
    bag.mkdir()
    with pytest.raises(FileExistsError, match='exists already'):
        BagWriter(bag).open()
    w = BagWriter(tmp_path / 'b2')
    with pytest.raises(RuntimeError, match='not open'):
        w.add_topic('cop')
    w.open()
    with pytest.raises(ValueError, match='not in the topic table'):
        w.add_topic('my/topic')
    assert w.add_topic('my/topic', 'std_msgs/msg/String') == '/my/topic'
    with pytest.raises(ValueError, match='recorded as'):
        w.add_topic('my/topic', 'std_msgs/msg/Header')
    with pytest.raises(ValueError, match='stamp_ns must be an int'):
        w.write('cop', b'', 1.5)
    with pytest.raises(ValueError, match='>= 0'):
        w.write('cop', b'', -1)
    with pytest.raises(ValueError, match='str to str'):
        w.set_custom_data('k', 3)
    with pytest.raises(ValueError, match='chunk_bytes'):
        BagWriter(tmp_path / 'b3', chunk_bytes=10)
    w.close()
    with pytest.raises(RuntimeError, match='opened before'):
        w.open()


def test_namespace(tmp_path) -> None:
    with BagWriter(tmp_path / 'bag', namespace='robot1') as w:
        w.write('cop', Vector3LikeEncoder('base_footprint').encode(0, 1.0, 2.0), 0)
        w.write('/diagnostics', b'\x00\x01\x00\x00' + bytes(12), 0)
    assert set(bag_summary(tmp_path / 'bag')['topics']) == {'/robot1/cop', '/diagnostics'}


def test_sequence_field_carries_the_record_number(tmp_path) -> None:
    """What write / write_many are given as sequence is what the mcap reader reads back."""
    import numpy as np
    from mcap.reader import make_reader

    enc = Vector3LikeEncoder('base_footprint')
    bag = tmp_path / 'bag'
    records = [1, 2, 3, 7, 2**32 - 1, 2**32, 2**32 + 5, np.int64(9)]
    with BagWriter(bag, chunk_bytes=1024) as w:     # small chunks: several chunks
        w.write('run_info', json_string(TYPES, {'scenario': 'test'}), 0)   # no record: 0
        for k, seq in enumerate(records):
            ns = (k + 1) * 1_000_000
            data = enc.encode(ns, 0.0, 0.0, 0.0)
            w.write_many(ns, [('cop', data), ('left_foot/cop', data)], seq)
        w.write('mock/truth/cop', point_stamped(TYPES, 0.5, 'base_footprint', 1.0, 2.0),
                10**9, -1)                                                   # object, -1
    with (bag / 'bag.mcap').open('rb') as f:
        read = [(channel.topic, message.sequence)
                for _, channel, message in make_reader(f).iter_messages(log_time_order=False)]
    wrapped = [int(s) % 2**32 for s in records]
    assert [s for t, s in read if t == '/cop'] == wrapped
    assert [s for t, s in read if t == '/left_foot/cop'] == wrapped
    assert [s for t, s in read if t == '/run_info'] == [0]
    assert [s for t, s in read if t == '/mock/truth/cop'] == [2**32 - 1]


@pytest.mark.parametrize('bad', [True, 1.5, 'seven'])
def test_a_sequence_that_is_no_integer_is_refused(tmp_path, bad) -> None:
    enc = Vector3LikeEncoder('base_footprint')
    with BagWriter(tmp_path / 'bag') as w:
        data = enc.encode(0, 0.0, 0.0, 0.0)
        with pytest.raises(ValueError, match='sequence must be an int'):
            w.write_many(1000, [('cop', data)], bad)
        with pytest.raises(ValueError, match='sequence must be an int'):
            w.write('cop', data, 1000, bad)
