"""The record ring, the wake-up and the message pipes: the writer never waits, losses are exact."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from biped_balance.loop.ipc import (
    PIPE_BUF,
    Field,
    MessagePipe,
    RecordLayout,
    RingReader,
    RingWriter,
    Wakeup,
    create_ring_file,
    fit_text,
)

LAYOUT = RecordLayout((Field('seq', 'i8'), Field('q_rad', 'f8', 3, 'rad', 'joint angles'),
                       Field('note', 'text', 10)))


def _ring(slots: int) -> tuple[int, RingWriter]:
    fd = create_ring_file(LAYOUT, slots)
    return fd, RingWriter(fd, LAYOUT, slots)


def test_layout_is_defined_once_with_units_and_refuses_bad_fields():
    assert LAYOUT.dtype.names == ('seq', 'q_rad', 'note')
    assert LAYOUT.size % 8 == 0 and LAYOUT.dtype['note'].itemsize == 16
    table = LAYOUT.table()
    assert '| `q_rad` | f8[3] | rad | joint angles |' in table
    assert '| `note` | utf-8[10] |' in table
    rec = LAYOUT.empty()
    LAYOUT.pack({'seq': 4, 'q_rad': (1.0, 2.0, 3.0), 'note': 'déjà vu, far too long'}, rec)
    assert int(rec['seq']) == 4 and rec['q_rad'].tolist() == [1.0, 2.0, 3.0]
    assert RecordLayout.text(rec['note']) == 'déjà vu,'  # cut to 10 bytes, whole characters
    with pytest.raises(ValueError, match='duplicate'):
        RecordLayout((Field('a'), Field('a')))
    with pytest.raises(ValueError, match='kind'):
        Field('a', 'f4')
    with pytest.raises(ValueError, match='identifier'):
        Field('a b')
    with pytest.raises(ValueError, match='count'):
        Field('a', 'f8', 0)
    with pytest.raises(KeyError):
        LAYOUT.pack({'nope': 1}, rec)
    assert fit_text('ab€', 3) == 'ab'


def test_the_writer_never_blocks_without_a_reader_and_the_reader_counts_losses_exactly():
    fd, w = _ring(8)
    try:
        for n in range(1, 101):  # nobody reads: it laps the ring 12 times
            assert w.put({'seq': n, 'q_rad': (n, n, n), 'note': str(n)}) == n
        r = RingReader(fd, LAYOUT, from_start=True)
        got = r.read()
        # 7 records are readable (the slot after the head may be being written)
        assert got['seq'].tolist() == list(range(94, 101))
        assert r.lost == 93 and r.read_count == 7 and r.torn == 0
        for n in range(101, 104):
            w.put({'seq': n, 'q_rad': (n, n, n), 'note': str(n)})
        assert r.read(limit=2)['seq'].tolist() == [101, 102]
        assert r.read()['seq'].tolist() == [103] and r.read().size == 0
        assert r.lost == 93 and r.read_count + r.lost == w.n
        late = RingReader(fd, LAYOUT)  # from the newest on
        assert late.read().size == 0 and late.head == 103 and late.writer_pid == os.getpid()
        r.close()
        late.close()
    finally:
        w.close()
        os.close(fd)


def test_a_slot_being_written_is_never_returned():
    fd, w = _ring(8)
    try:
        r = RingReader(fd, LAYOUT, from_start=True)
        w.put({'seq': 1})
        out = w.slot()  # the writer is inside record 2 ...
        out['seq'] = 2
        assert r.read()['seq'].tolist() == [1]  # ... which is not committed: not read
        w.commit()
        assert r.read()['seq'].tolist() == [2] and r.lost == 0
        r.close()
    finally:
        w.close()
        os.close(fd)


def test_a_reader_and_a_reader_layout_that_disagree_are_refused():
    fd, w = _ring(4)
    try:
        with pytest.raises(ValueError, match='disagree'):
            RingReader(fd, RecordLayout((Field('x'),)))
    finally:
        w.close()
        os.close(fd)
    blank = create_ring_file(LAYOUT, 4)
    try:
        with pytest.raises(ValueError, match='magic'):
            RingReader(blank, LAYOUT)
    finally:
        os.close(blank)
    with pytest.raises(ValueError, match='2 slots'):
        create_ring_file(LAYOUT, 1)


#: A writer process lapping a 4-slot ring as fast as it can; every field of record n is n.
RACER = '''
import sys, time
from biped_balance.loop.ipc import RingWriter
from test_ipc_layout import LAYOUT, SLOTS
fd, seconds = int(sys.argv[1]), float(sys.argv[2])
w = RingWriter(fd, LAYOUT, SLOTS)
print('ready', flush=True)
end = time.monotonic() + seconds
while time.monotonic() < end:
    for _ in range(100):
        n = w.n + 1
        out = w.slot()
        out['seq'] = n
        out['q_rad'] = (n, n, n)
        out['note'] = str(n).encode()
        w.commit()
print(w.n, flush=True)
'''


def test_a_reader_racing_a_writer_never_returns_a_torn_record(tmp_path):
    slots = 4
    (tmp_path / 'test_ipc_layout.py').write_text(
        'from biped_balance.loop.ipc import Field, RecordLayout\n'
        "LAYOUT = RecordLayout((Field('seq', 'i8'), Field('q_rad', 'f8', 3, 'rad', 'joint "
        "angles'), Field('note', 'text', 10)))\n"
        f'SLOTS = {slots}\n')
    fd = create_ring_file(LAYOUT, slots)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(tmp_path), os.environ.get('PYTHONPATH', '')) if p))
    proc = subprocess.Popen([sys.executable, '-c', RACER, str(fd), '2.0'], pass_fds=(fd,),
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        r = RingReader(fd, LAYOUT, from_start=True)
        last = 0
        while proc.poll() is None:
            got = r.read()
            seq = got['seq']
            assert np.all(np.diff(seq) > 0) and (seq.size == 0 or seq[0] > last)
            assert np.all(got['q_rad'] == seq[:, None].astype(float))  # never torn
            assert [RecordLayout.text(x) for x in got['note']] == [str(n) for n in seq]
            if seq.size:
                last = int(seq[-1])
        total = int(proc.stdout.readline())
        r.read()
        assert r.next - 1 == total and r.read_count + r.lost == total
        assert r.read_count > 0
        print(f'racer: {total} records, {r.read_count} read, {r.lost} lost, '
              f'{r.torn} torn while copied (discarded)')
        r.close()
    finally:
        proc.kill()
        proc.wait()
        os.close(fd)


def test_the_wakeup_never_blocks_the_writer_and_wakes_a_waiting_reader():
    w = Wakeup()
    try:
        assert not w.wait(0.01)
        for _ in range(10000):
            w.wake()
        assert w.wait(0.0) and not w.wait(0.01)  # one read takes the whole count
    finally:
        w.close()


def test_a_full_message_pipe_drops_and_counts_and_the_sender_never_waits():
    r, w = os.pipe()
    tx, rx = MessagePipe(w), MessagePipe(r)
    sent = 0
    while tx.send(('event', 'log', 'x' * 200, float(sent))):  # nobody reads meanwhile
        sent += 1
    assert tx.dropped == 1 and tx.sent == sent > 0
    assert not tx.send(('event', 'log', 'x' * 200, 0.0)) and tx.dropped == 2
    got = []
    while len(got) < sent and rx.wait(1.0):
        got += rx.receive()
    assert [m[3] for m in got] == [float(i) for i in range(sent)]  # whole, in order
    assert tx.send(('answer', 1, None))
    assert rx.wait(1.0) and rx.receive() == [('answer', 1, None)] and not rx.eof
    with pytest.raises(ValueError, match='larger than a frame'):
        tx.send('z' * PIPE_BUF)
    tx.close()
    assert rx.wait(1.0) and rx.receive() == [] and rx.eof
    rx.close()
    r, w = os.pipe()
    tx = MessagePipe(w)
    os.close(r)
    assert not tx.send('gone') and tx.broken and tx.dropped == 1
    tx.close()


def test_the_fields_travel_to_the_other_process_by_pickle():
    import pickle

    again = pickle.loads(pickle.dumps(LAYOUT.fields))
    assert RecordLayout(again).dtype == LAYOUT.dtype


def test_the_balance_cycle_record_has_every_1khz_topic_and_fits_a_ring():
    from biped_balance.loop.cycle_record import cycle_fields
    from biped_balance.loop.process_host import ProcessSpec

    with pytest.raises(ValueError, match='>= 1'):
        cycle_fields(0, 8)
    fields = cycle_fields(4, 8, truth=True)
    layout = ProcessSpec(factory='m:f', fields=fields).layout()
    names = set(layout.dtype.names)
    for name in ('joint_position_rad', 'left_force_n', 'load_cells_n', 'cop_m',
                 'command_effort_nm', 'faults', 'truth_ground_rad', 'sample_to_command_ns',
                 'seq', 'period_ns'):
        assert name in names
    assert layout.dtype['joint_position_rad'].shape == (4,)
    assert layout.dtype['load_cells_n'].shape == (8,)
    assert 'truth_push_n' not in {f.name for f in cycle_fields(4, 8)}
    assert all(f.unit for f in fields if f.kind == 'f8')  # every float has its unit
    fd = create_ring_file(layout, 4096)  # four seconds at 1 kHz
    try:
        w = RingWriter(fd, layout, 4096)
        w.put({'faults': 'bridge: ' + 'x' * 400, 'joint_position_rad': (1, 2, 3, 4)})
        r = RingReader(fd, layout, from_start=True)
        rec = r.read()[0]
        assert rec['joint_position_rad'].tolist() == [1.0, 2.0, 3.0, 4.0]
        assert len(RecordLayout.text(rec['faults'])) == 256
        r.close()
        w.close()
    finally:
        os.close(fd)
