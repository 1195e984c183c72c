"""The cycle process's shared memory: writer cost, put-to-read latency, request round trip.

Figures (`ipc.`):

- `put_p50_us` / `put_p99_us`: one record written into the ring in this process (slot,
  the cycle's fields from a mapping as the host packs `EchoCycle`'s, the host's int64 fields
  in one assignment, commit with its eventfd wake-up), back to back;
- `host_step_p50_us` / `host_step_p99_us`: in the cycle process at 1 kHz, the start of a
  cycle to its record written (request poll, `EchoCycle.step`, the record): the records'
  `step_ns`;
- `read_latency_p50_us` / `_p99_us` / `_max_us`: a record's `put_ns` to its return from
  `CycleProcess.records` in this process, woken by the eventfd (the newest record of each
  wake-up: the one the wake-up was for); `records_lost` over the run;
- `request_rtt_p50_us` / `_p99_us`: a `process.ping` request sent to its answer received
  (the cycle polls requests once per period, so back-to-back requests take about one);
- with `--face`, what the cycle did while its face (a process of its own running
  `CycleProcess`) was stopped with SIGSTOP for `--face-s` seconds (`face_stop_*`: cycles
  and longest period in that window, from the records the face reads after SIGCONT; the
  records it lost) and after the face was killed with SIGKILL (`face_kill_*`: from the
  ring read through /proc/<cycle pid>/fd, the records of the `--face-s` seconds after).

Run: `python bench/ipc.py [--duration S] [--json]`. The machine's load is in the figures
(a shared machine's figures are not the design's).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

from biped_balance.loop.ipc import RingWriter, Wakeup, create_ring_file  # noqa: E402
from biped_balance.loop.process_host import HOST_FIELDS, CycleProcess, echo_spec  # noqa: E402


def _pcts(values_ns: Sequence[float] | np.ndarray, name: str,
          pcts: Sequence[int] = (50, 99)) -> dict[str, float]:
    a = np.asarray(values_ns, dtype=np.float64) * 1e-3
    if a.size == 0:
        return {f'{name}_p{p}_us': float('nan') for p in pcts}
    return {f'{name}_p{p}_us': float(np.percentile(a, p)) for p in pcts}


def put_cost(n: int = 20000) -> dict[str, float]:
    """Records written back to back in this process (as the cycle process writes them)."""
    spec = echo_spec()
    layout = spec.layout()
    fd = create_ring_file(layout, spec.slots)
    wake = Wakeup()
    writer = RingWriter(fd, layout, spec.slots, wake)
    host = writer.fields_view([f.name for f in HOST_FIELDS])
    clock = time.perf_counter_ns
    costs = np.empty(n, dtype=np.int64)
    try:
        for k in range(n):
            record = {'count': k, 'value': 0.0, 'values': (k, k, k, k), 'note': str(k)}
            t0 = clock()
            index = writer.next_index
            out = writer.slot()
            layout.pack(record, out)
            host[index] = (k + 1, t0, t0, 1_000_000, 0, t0, 0, 0, 0, 0)
            writer.commit()
            costs[k] = clock() - t0
    finally:
        writer.close()
        wake.close()
        os.close(fd)
    return _pcts(costs, 'put')


def cross_process(duration_s: float, pings: int = 500) -> dict[str, float]:
    """The echo cycle at 1 kHz in its process: read latency, its step, request round trips."""
    cp = CycleProcess(echo_spec()).start()
    try:
        latency, steps = [], []
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            got = cp.records(0.1)
            now = time.monotonic_ns()
            if got.size:
                latency.append(now - int(got['put_ns'][-1]))
                steps.append(got['step_ns'])
        rtt = []
        for _ in range(pings):
            t0 = time.perf_counter_ns()
            reason = cp.request('process.ping', timeout_s=5.0)
            rtt.append(time.perf_counter_ns() - t0)
            if reason is not None:
                msg = f'ping refused: {reason}'
                raise RuntimeError(msg)
        cp.reader.read()
        lost = cp.reader.lost
    finally:
        rc = cp.stop()
    if rc != 0:
        msg = f'the cycle process exited {rc}'
        raise RuntimeError(msg)
    out = _pcts(latency, 'read_latency')
    out['read_latency_max_us'] = float(np.max(latency)) * 1e-3 if latency else float('nan')
    out['records_lost'] = float(lost)
    out.update(_pcts(np.concatenate(steps) if steps else [], 'host_step'))
    out.update(_pcts(rtt, 'request_rtt'))
    return out


#: The face of `face_figures`: starts the cycle process, says its pid and ring descriptor,
#: reads the ring until stdin closes, then saves the start times and periods it read.
FACE = '''
import json, select, sys
import numpy as np
from biped_balance.loop.process_host import CycleProcess, echo_spec
cp = CycleProcess(echo_spec(spec_slots=int(sys.argv[2]))).start()
print(json.dumps({'child': cp.pid, 'ring_fd': cp._fds[0]}), flush=True)
starts, periods = [], []
while not select.select([sys.stdin], [], [], 0)[0]:
    got = cp.records(0.05)
    starts.append(got['t_start_ns'].copy())
    periods.append(got['period_ns'].copy())
np.savez(sys.argv[1], starts=np.concatenate(starts), periods=np.concatenate(periods),
         lost=cp.reader.lost)
cp.stop()
'''


def window_figures(starts: np.ndarray, periods: np.ndarray, lo: int, hi: int,
                   prefix: str) -> dict[str, float]:
    """Cycles started in [lo, hi] (ns) and their longest period, µs, named `prefix_*`."""
    inside = (starts >= lo) & (starts <= hi)
    p = periods[inside]
    return {f'{prefix}_cycles': float(inside.sum()),
            f'{prefix}_period_max_us': float(p.max()) * 1e-3 if p.size else float('nan')}


def face_figures(window_s: float, tmp: Path) -> dict[str, float]:
    """The cycle while its face is stopped (SIGSTOP), then after it is killed (SIGKILL)."""
    import json
    import signal
    import subprocess

    from biped_balance.loop.ipc import RingReader

    out: dict[str, float] = {}
    slots = int(window_s * 1000 * 2 + 2000)  # the whole window stays in the ring
    layout = echo_spec(spec_slots=slots).layout()
    for mode in ('stop', 'kill'):
        saved = tmp / f'face_{mode}.npz'
        face = subprocess.Popen([sys.executable, '-c', FACE, str(saved), str(slots)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        info = json.loads(face.stdout.readline())
        child = info['child']
        try:
            time.sleep(1.0)
            if mode == 'stop':
                lo = time.monotonic_ns()
                face.send_signal(signal.SIGSTOP)
                time.sleep(window_s)
                hi = time.monotonic_ns()
                face.send_signal(signal.SIGCONT)
                time.sleep(0.5)
                face.stdin.close()
                face.wait(30)
                data = np.load(saved)
                out.update(window_figures(data['starts'], data['periods'], lo, hi,
                                           'face_stop'))
                out['face_stop_records_lost'] = float(data['lost'])
            else:
                fd = os.open(f"/proc/{child}/fd/{info['ring_fd']}", os.O_RDWR)
                lo = time.monotonic_ns()
                face.kill()
                face.wait()
                time.sleep(window_s)
                hi = time.monotonic_ns()
                reader = RingReader(fd, layout, from_start=True)
                got = reader.read()
                out.update(window_figures(got['t_start_ns'], got['period_ns'], lo, hi,
                                           'face_kill'))
                out['face_kill_cycle_alive'] = float(Path(f'/proc/{child}').exists())
                reader.close()
                os.close(fd)
        finally:
            if face.poll() is None:
                face.kill()
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGTERM)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=10.0,
                        help='seconds of the cross-process run (default 10)')
    parser.add_argument('--face', action='store_true',
                        help="also the cycle while its face is SIGSTOPped, then SIGKILLed")
    parser.add_argument('--face-s', type=float, default=5.0,
                        help='seconds of each face window (default 5)')
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    args = parser.parse_args(argv)
    figures = {**put_cost(), **cross_process(args.duration)}
    if args.face:
        import tempfile

        with tempfile.TemporaryDirectory(prefix='ipc_face_') as tmp:
            figures.update(face_figures(args.face_s, Path(tmp)))
    figures['loadavg_1min'] = os.getloadavg()[0]
    for name, value in figures.items():
        unit = 'us' if name.endswith('_us') else ''
        if args.json:
            print(json.dumps({'name': f'ipc.{name}', 'value': value, 'unit': unit}), flush=True)
        else:
            print(f'ipc.{name:<28} {value:>12.4g} {unit}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
