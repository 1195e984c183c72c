"""The cycle process: requests answered, signals, the face's death and hang, no rclpy, no leak.

Liveness only: every wait is a generous timeout (a busy 2-core machine), no speed asserted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from biped_balance.loop.process_host import (
    HOST_FIELDS,
    CycleProcess,
    ProcessSpec,
    echo_spec,
)

REPO = Path(__file__).resolve().parents[3]
LIVENESS_S = 30.0


def _wait_for(cond, timeout_s: float = LIVENESS_S, step_s: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step_s)
    return bool(cond())


def _progress(path: Path) -> int:
    text = path.read_text().strip() if path.exists() else ''
    return int(text) if text else 0


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != 'Z'


def _shm_names() -> set[str]:
    return set(os.listdir('/dev/shm')) if os.path.isdir('/dev/shm') else set()


def _new_shm(before: set[str]) -> set[str]:
    """Entries this test could have left: SharedMemory's (psm_) or a cycle ring's name."""
    return {n for n in _shm_names() - before if n.startswith(('psm_', 'cycle', 'wnsm_'))}


def test_a_spec_refuses_bad_values_in_the_parent():
    with pytest.raises(ValueError, match='module:callable'):
        ProcessSpec(factory='no_colon')
    with pytest.raises(ValueError, match='on_face_lost'):
        echo_spec(spec_on_face_lost='panic')
    with pytest.raises(ValueError, match='slots'):
        echo_spec(spec_slots=1)
    with pytest.raises(ValueError, match='period_s'):
        echo_spec(spec_period_s=0.0)
    assert echo_spec().layout().dtype.names[:len(HOST_FIELDS)] == tuple(
        f.name for f in HOST_FIELDS)


def test_requests_are_answered_and_records_flow_then_sigterm_shuts_down_and_exits_0(tmp_path):
    before = _shm_names()
    done = tmp_path / 'shutdown'
    cp = CycleProcess(echo_spec(shutdown_path=str(done))).start()
    try:
        assert _alive(cp.pid) and cp.events[0][0] == 'ready'
        assert cp.request('set', 2.5) is None
        assert cp.request('set', float('nan')) == 'set: needs a finite number, got nan'
        assert cp.request('refuse') == 'refused as asked'
        assert cp.request('warp') == "unknown request 'warp'"
        assert cp.request('process.ping') is None
        seen: list[np.ndarray] = []

        def set_value_seen() -> bool:
            seen.append(cp.records(1.0))
            return bool(seen[-1].size) and seen[-1]['value'][-1] == 2.5

        assert _wait_for(set_value_seen)  # the accepted request shows in the records
        got = np.concatenate(seen)
        assert np.all(np.diff(got['seq']) == 1) and cp.reader.lost == 0
        assert np.all(got['values'] == got['count'][:, None])
        assert np.all(got['put_ns'] >= got['t_start_ns'])
        # the ring has no name: mapped from a memfd, nothing under /dev/shm
        maps = Path(f'/proc/{cp.pid}/maps').read_text()
        assert '/memfd:cycle-ring' in maps and '/dev/shm/' not in maps
        assert cp.request('emit', 'hello') is None

        def hello_seen() -> bool:
            cp.poll()
            return any(e[:2] == ('log', 'hello') for e in cp.events)

        assert _wait_for(hello_seen)
    finally:
        rc = cp.stop()
    assert rc == 0
    assert done.read_text().startswith('shutdown ')
    assert [e[:2] for e in cp.events][-1] == ('stopped', 'SIGTERM')
    assert _new_shm(before) == set()


def test_a_notification_is_run_by_the_cycle_and_never_answered():
    """notify: the cycle runs it like a request; no answer comes back, a refusal is dropped."""
    cp = CycleProcess(echo_spec()).start()
    try:
        for value in (1.0, float('nan'), 7.5):  # nan: refused by the cycle, nobody told
            assert cp.notify('set', value)
        seen: list[np.ndarray] = []

        def value_seen() -> bool:
            seen.append(cp.records(1.0))
            return bool(seen[-1].size) and seen[-1]['value'][-1] == 7.5

        assert _wait_for(value_seen)
        assert cp.request('process.ping') is None  # answered after the notifications ran
        assert cp.unclaimed_answers == 0  # nothing kept for the notifications
        assert cp.request('set', 3.0) is None  # the ids of requests go on as before
    finally:
        assert cp.stop() == 0


def test_sigint_also_stops_with_the_shutdown_and_exit_0(tmp_path):
    done = tmp_path / 'shutdown'
    cp = CycleProcess(echo_spec(shutdown_path=str(done))).start()
    assert cp.stop(sig=signal.SIGINT) == 0
    assert done.exists() and cp.events[-1][:2] == ('stopped', 'SIGINT')


def test_a_failing_cycle_runs_its_shutdown_at_once_and_exits_1(tmp_path):
    done = tmp_path / 'shutdown'
    cp = CycleProcess(echo_spec(shutdown_path=str(done)), stderr=subprocess.PIPE).start()
    try:
        assert cp.request('fail') is None
        assert _wait_for(lambda: not cp.alive)
        assert cp.returncode == 1
        assert done.exists()  # the zero-torque shutdown ran after the failed step
        cp.poll()
        assert any(e[0] == 'error' and 'failing as asked' in e[1] for e in cp.events)
    finally:
        cp.stop()
        err = cp.proc.stderr.read().decode()
    assert 'cycle stopped: RuntimeError' in err


def test_a_cycle_that_cannot_be_built_is_reported_by_start():
    spec = ProcessSpec(factory='biped_balance.loop.process_host:NoSuchCycle')
    with pytest.raises(RuntimeError, match=r'did not start.*NoSuchCycle'):
        CycleProcess(spec, stderr=subprocess.DEVNULL).start()


def test_the_child_never_imports_rclpy_even_when_the_face_has(ros_env, tmp_path):
    import rclpy  # noqa: F401 (the face has it)

    cp = CycleProcess(echo_spec()).start()
    try:
        for name in ('rclpy', 'rcl_interfaces', 'rclpy._rclpy_pybind11'):
            assert cp.request('module_loaded', name) is None  # not in the child's sys.modules
        assert cp.request('module_loaded', 'numpy') == 'numpy is imported'  # the check works
        maps = Path(f'/proc/{cp.pid}/maps').read_text()
        assert '_rclpy_pybind11' not in maps
    finally:
        assert cp.stop() == 0


#: The face as a process of its own (the tests kill and stop it): starts the cycle process,
#: says its pid, then reads the ring until told to end (stdin closed) and reports.
FACE = '''
import json, sys, numpy as np
from biped_balance.loop.process_host import CycleProcess, echo_spec
kwargs = json.loads(sys.argv[1])
cp = CycleProcess(echo_spec(**kwargs)).start()
print(json.dumps({'child': cp.pid}), flush=True)
seqs, torn_free, dropped = [], True, 0
import select
while not select.select([sys.stdin], [], [], 0)[0]:
    got = cp.records(0.1)
    if got.size:
        seqs.append(got['seq'].copy())
        torn_free &= bool(np.all(got['values'] == got['count'][:, None]))
        dropped = max(dropped, int(got['events_dropped'].max()))
    cp.poll()
s = np.concatenate(seqs) if seqs else np.zeros(0, dtype=np.int64)
gaps = int(np.sum(np.diff(s) - 1)) if s.size else 0
print(json.dumps({'read': int(s.size), 'lost': cp.reader.lost, 'gaps': gaps,
                  'first': int(s[0]) if s.size else 0, 'last': int(s[-1]) if s.size else 0,
                  'torn_free': torn_free, 'events_dropped': dropped,
                  'rc': cp.stop()}), flush=True)
'''


def _face(tmp_path: Path, **kwargs) -> tuple[subprocess.Popen, int, Path]:
    err = tmp_path / 'child.err'
    proc = subprocess.Popen([sys.executable, '-c', FACE, json.dumps(kwargs)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=open(err, 'wb'), text=True)  # noqa: SIM115
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        pytest.fail(f'the face did not start: {err.read_text()}')
    return proc, json.loads(line)['child'], err


def test_face_sigkill_the_cycle_keeps_running_until_sigterm_then_shuts_down(tmp_path):
    before = _shm_names()
    progress, done = tmp_path / 'progress', tmp_path / 'shutdown'
    face, child, err = _face(tmp_path, progress_path=str(progress), shutdown_path=str(done))
    try:
        assert _wait_for(lambda: _progress(progress) > 0)
        face.kill()  # SIGKILL: no goodbye
        face.wait()
        assert _wait_for(lambda: 'is gone: the cycle keeps running' in err.read_text())
        n = _progress(progress)
        assert _wait_for(lambda: _progress(progress) > n + 100)  # still cycling, orphaned
        assert _alive(child) and not done.exists()
        os.kill(child, signal.SIGTERM)  # the operator's stop, to the pid it logged
        assert _wait_for(lambda: done.exists() and not _alive(child))
        assert f'stop it with SIGINT or SIGTERM to pid {child}' in err.read_text()
        assert 'stopped (SIGTERM)' in err.read_text()
    finally:
        if _alive(child):
            os.kill(child, signal.SIGKILL)
    assert _new_shm(before) == set()


def test_face_sigkill_with_on_face_lost_stop_shuts_down_at_once(tmp_path):
    done = tmp_path / 'shutdown'
    face, child, err = _face(tmp_path, shutdown_path=str(done), spec_on_face_lost='stop')
    try:
        face.kill()
        face.wait()
        assert _wait_for(lambda: done.exists() and not _alive(child))
        assert 'zero-torque stop' in err.read_text()
    finally:
        if _alive(child):
            os.kill(child, signal.SIGKILL)


def test_face_sigstop_the_cycle_does_not_wait_and_the_face_counts_what_it_lost(tmp_path):
    progress = tmp_path / 'progress'
    # a small ring and an event every cycle: both overflow while the face is stopped
    face, child, _ = _face(tmp_path, progress_path=str(progress), chatty=True,
                           spec_slots=64)
    try:
        assert _wait_for(lambda: _progress(progress) > 0)
        face.send_signal(signal.SIGSTOP)
        n = _progress(progress)
        # the cycle goes on while its reader is stopped: more than the ring and the pipe
        assert _wait_for(lambda: _progress(progress) > n + 2000)
        face.send_signal(signal.SIGCONT)
        time.sleep(0.3)
        face.stdin.close()  # end of the face's reading: it reports
        report = json.loads(face.stdout.readline())
        face.wait(LIVENESS_S)
    finally:
        face.kill()
        if _alive(child):
            os.kill(child, signal.SIGKILL)
    assert report['torn_free']
    assert report['lost'] > 0 and report['gaps'] == report['lost'] - (report['first'] - 1)
    assert report['read'] + report['lost'] == report['last']
    assert report['events_dropped'] > 0  # the event pipe filled and the cycle went on
    assert report['rc'] == 0


def test_parent_sigkill_leaves_no_segment_after_the_child_ends(tmp_path):
    before = _shm_names()
    face, child, _ = _face(tmp_path)
    face.kill()
    face.wait()
    os.kill(child, signal.SIGKILL)  # both gone without any clean-up
    assert _wait_for(lambda: not _alive(child))
    assert _new_shm(before) == set()


def test_the_ring_and_the_wakeup_reach_only_the_cycle_process(tmp_path):
    cp = CycleProcess(echo_spec()).start()
    try:
        ring_fd, wake_fd = cp.ring_fd, cp.wakeup.fd
        assert ring_fd >= 0
        assert not os.get_inheritable(ring_fd) and not os.get_inheritable(wake_fd)
        # another child of the face (close_fds off on purpose) does not get them
        code = ('import os; print(sorted(os.readlink(f"/proc/self/fd/{n}") '
                'for n in os.listdir("/proc/self/fd") if os.path.exists(f"/proc/self/fd/{n}")))')
        out = subprocess.run([sys.executable, '-c', code], close_fds=False,
                             capture_output=True, text=True, check=True, timeout=LIVENESS_S)
        assert 'memfd:cycle-ring' not in out.stdout and 'eventfd' not in out.stdout
        links = [os.readlink(f'/proc/{cp.pid}/fd/{n}') for n in os.listdir(f'/proc/{cp.pid}/fd')]
        assert any('memfd:cycle-ring' in x for x in links)
        assert any('eventfd' in x for x in links)
        assert cp.request('process.ping') is None  # the cycle process has them
    finally:
        assert cp.stop() == 0


def test_a_killed_cycle_process_is_seen_by_the_face_and_leaves_no_segment():
    before = _shm_names()
    cp = CycleProcess(echo_spec()).start()
    try:
        assert _wait_for(lambda: cp.reader.head > 0)
        os.kill(cp.pid, signal.SIGKILL)
        assert _wait_for(lambda: not cp.alive)
        assert cp.returncode == -signal.SIGKILL
        head = cp.reader.head
        time.sleep(0.05)
        assert cp.reader.head == head  # nobody writes any more
        assert cp.request('set', 1.0) == 'set: the cycle process is not running'
    finally:
        cp.stop()
    assert _new_shm(before) == set()


def _policies(pid: int) -> dict[int, int]:
    """Each thread's scheduling policy (/proc stat field 41: 0 SCHED_OTHER, 1 SCHED_FIFO)."""
    out = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        fields = Path(f'/proc/{pid}/task/{tid}/stat').read_text().rsplit(')', 1)[1].split()
        out[int(tid)] = int(fields[41 - 3])
    return out


def test_the_cycle_processs_main_thread_has_the_loop_threads_scheduling():
    # a SCHED_OTHER main thread holding the GIL, preempted by a busy process, stalls the
    # real-time loop thread at its next deadline: both Python threads run at its priority
    # (the others, e.g. OpenBLAS's, never take the GIL)
    cp = CycleProcess(echo_spec(spec_realtime_priority=10)).start()
    try:
        granted = cp.events[0][1]
        policies = _policies(cp.pid)
        fifo = {tid for tid, p in policies.items() if p == os.SCHED_FIFO}
        if 'SCHED_FIFO 10' in granted:
            assert cp.pid in fifo and len(fifo) >= 2, policies  # main + the loop thread
        else:  # refused here (no privilege): nobody has it
            assert 'refused' in granted and not fifo, policies
    finally:
        assert cp.stop() == 0


def _locked_kib(pid: int) -> int:
    """VmLck of a process (/proc/PID/status), KiB."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmLck:'):
            return int(line.split()[1])
    return 0


def test_the_cycle_process_locks_its_memory_when_asked():
    cp = CycleProcess(echo_spec(spec_lock_memory=True)).start()
    try:
        granted = cp.events[0][1]
        if 'memory locked' in granted:
            assert _locked_kib(cp.pid) > 10_000, granted  # the interpreter and numpy at least
        else:  # no privilege here: said so, with the limit
            assert 'memory not locked (mlockall refused' in granted and 'RLIMIT_MEMLOCK' in granted
            assert _locked_kib(cp.pid) == 0
    finally:
        assert cp.stop() == 0
    cp = CycleProcess(echo_spec()).start()  # not asked: nothing locked
    try:
        assert 'memory not locked (not requested)' in cp.events[0][1]
        assert _locked_kib(cp.pid) == 0
    finally:
        assert cp.stop() == 0


def test_a_refused_memory_lock_names_the_limit():
    # a process without the privilege and with a 64 KiB RLIMIT_MEMLOCK (as a user's default
    # can be) asks: refused, the reason and the limit in the text, nothing locked
    code = (
        'import os, resource\n'
        'from biped_common.realtime import lock_memory  # imported first: as root\n'
        'resource.setrlimit(resource.RLIMIT_MEMLOCK, (65536, 65536))\n'
        'if os.geteuid() == 0:\n'
        '    os.setgid(65534); os.setuid(65534)  # nobody: without CAP_IPC_LOCK\n'
        'print(lock_memory(True))\n'
        "print(open('/proc/self/status').read().split('VmLck:')[1].split()[0])\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True, cwd=REPO).stdout.splitlines()
    assert out[0].startswith('memory not locked (mlockall refused: ') and out[0].endswith(
        'RLIMIT_MEMLOCK 64 KiB)'), out
    assert out[1] == '0'


def test_the_main_thread_asks_the_loops_policy_only_when_the_loop_got_it():
    from biped_balance.loop.process_child import match_loop_scheduling

    asked = []

    class _Loop:
        granted = 'SCHED_FIFO 40, cpu latency not requested'

    def ask(p: int) -> str:
        asked.append(p)
        return f'SCHED_FIFO {p}'

    assert match_loop_scheduling(_Loop(), 40, ask) == 'SCHED_FIFO 40' and asked == [40]
    _Loop.granted = 'SCHED_OTHER (SCHED_FIFO 40 refused: [Errno 1])'
    assert match_loop_scheduling(_Loop(), 40, ask).startswith('SCHED_OTHER') and asked == [40]
    _Loop.granted = 'SCHED_OTHER (not requested)'
    assert match_loop_scheduling(_Loop(), 0, ask).startswith('SCHED_OTHER') and asked == [40]
