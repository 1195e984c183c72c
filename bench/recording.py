"""A long recording of the composed suite: does the bag keep every message, and can it be read?

The `balance_suite` executable runs with the mock (`mock:=true`, `--scenario`, default
pilot-slope; after the scenario's 20 s the mock keeps its last ground and the suite keeps
balancing) and `record:=true` for `--duration` seconds (default 60; `--long`: one hour),
then is stopped with SIGINT as an operator would (Ctrl-C), which closes the bag. Then:

- the bag: size, messages, duration, write throughput (MB/s and messages/s over the run);
- integrity, read by the report itself (`biped-balance report`): per 1 kHz topic the
  messages, the sequence gaps (each message's MCAP sequence is the number of the cycle
  record it was made from: a skipped number is a message the recorder lost) and the stamp
  gaps (a step over 1.5 publish periods) whose sequence is contiguous (periods the cycle
  itself missed: deadlines, no message lost); and from the bag's /diagnostics the suite's
  own counts: the records its ROS face lost (`face_records_lost`) and the cycle's missed
  deadlines (`missed_deadlines`);
- the report: the wall time of `build_report` on the bag (target for an hour: < 60 s).

Targets printed beside the figures: 0 messages lost on every 1 kHz topic, 0 face records
lost, the report of a one-hour bag in under 60 s. A machine busy with other work starves
the face's thread: the suite runs with a ring of `--handoff-capacity` records (default
65536, 65 s of a 1 kHz cycle, about 74 MB of shared memory with the mock's record; the
suite's own default is 4096, 4 s) so that a face stalled for tens of seconds catches up
instead of losing records. The figures say the load average they ran under.

DDS stays on loopback (bench/ros_loop.py's `dds_env`). The bag goes to `--bag-dir` (default
a temporary directory, removed at the end unless `--keep`): an hour is about 7.5 GB.

Run: `python bench/recording.py [--duration S | --long] [--handoff-capacity N] [--keep]
[--json]`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for _p in (str(REPO), str(REPO / 'bench')):
    if _p not in sys.path:  # run as a script from a checkout
        sys.path.insert(0, _p)

import ros_loop  # noqa: E402 (bench/ros_loop.py: the graph, the env)

#: Seconds the suite may take to open its bag (rclpy import, DDS discovery, the child).
START_TIMEOUT_S = 90.0
#: An hour, the issue's long run.
LONG_S = 3600.0
#: The report of a one-hour bag should take less than this, s.
REPORT_TARGET_S = 60.0
#: Records of the suite's shared ring here (its `handoff_capacity`; the suite's default 4096).
HANDOFF_CAPACITY = 65536
#: Bytes of one ring slot beside the record: its sequence number.
SLOT_HEAD_BYTES = 8


def _bag_dirs(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.is_dir() and any(p.glob('*.mcap')))


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def face_counters(bag: Path) -> dict[str, float]:
    """The last /diagnostics values of the suite's cycle status (face_records_lost ...)."""
    from biped_balance.report.bagio import open_bag, typestore
    from biped_common.messages import read_diagnostics

    opened = open_bag(bag)
    topic = next((t for t in opened.topics if t.endswith('/diagnostics')), None)
    if topic is None:
        return {}
    ts = typestore()
    last: dict[str, float] = {}
    for _, msgtype, _, raw in opened.messages({topic}):
        _, statuses = read_diagnostics(ts.deserialize_cdr(raw, msgtype))
        for s in statuses:
            if s.name.endswith(': cycle'):
                values = dict(s.values)
                for key in ('face_records_lost', 'cycle_events_dropped', 'publish_errors',
                            'overruns', 'missed_deadlines', 'cycles'):
                    if key in values:
                        with contextlib.suppress(ValueError):
                            last[key] = float(values[key])
    return last


def run(args: argparse.Namespace) -> dict[str, float | str]:
    """The recording; its figures."""
    env = ros_loop.dds_env(args.domain_id)
    root = Path(args.bag_dir) if args.bag_dir else Path(tempfile.mkdtemp(prefix='recording_'))
    root.mkdir(parents=True, exist_ok=True)
    log_dir = root / 'logs'
    log_dir.mkdir(exist_ok=True)
    print(f'recording: {args.duration:g} s, bag under {root}, ROS_DOMAIN_ID='
          f'{env["ROS_DOMAIN_ID"]}, loopback only', file=sys.stderr)
    figures: dict[str, float | str] = {'duration_s': args.duration}
    figures['handoff_capacity'] = float(args.handoff_capacity)
    record_bytes = suite_record_bytes()
    if record_bytes:
        figures['ring_mb'] = args.handoff_capacity * (SLOT_HEAD_BYTES + record_bytes) / 1e6
    graph = ros_loop.Graph('composed', log_dir, env=env, record='true', bag_dir=str(root),
                           scenario=args.scenario,
                           extra_params={'handoff_capacity': args.handoff_capacity})
    loads = [os.getloadavg()[0]]
    with graph:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not _bag_dirs(root):
            if graph.dead() or time.monotonic() > deadline:
                tail = graph.proc('balance_suite').output_text()[-2000:]
                msg = f'balance_suite opened no bag ({graph.dead()}):\n{tail}'
                raise RuntimeError(msg)
            time.sleep(0.1)
        bag = _bag_dirs(root)[0]
        start = time.monotonic()
        next_note = start + 60.0
        while (now := time.monotonic()) - start < args.duration:
            if graph.dead():
                figures['ended_early'] = ', '.join(graph.dead())
                break
            if now >= next_note:
                loads.append(os.getloadavg()[0])
                print(f'recording: {now - start:6.0f} s, bag {_size(bag) / 1e6:8.0f} MB, '
                      f'load {loads[-1]:.1f}', file=sys.stderr)
                next_note += 60.0
            time.sleep(0.5)
        recorded_s = time.monotonic() - start
        loads.append(os.getloadavg()[0])
        codes = graph.stop()
    figures['suite_exit'] = float(codes.get('balance_suite') or 0)
    size = _size(bag)
    from biped_balance.report.bagio import open_bag
    from biped_balance.report.document import build_report

    opened = open_bag(bag)
    messages = opened.message_count or 0
    figures['bag_mb'] = size / 1e6
    figures['bag_messages'] = float(messages)
    figures['bag_indexed'] = float(opened.indexed)
    figures['write_mb_per_s'] = size / 1e6 / recorded_s
    figures['write_messages_per_s'] = messages / recorded_s
    t0 = time.perf_counter()
    summary = build_report([bag], root / 'report', progress=False, warn=lambda _: None)
    figures['report_wall_s'] = time.perf_counter() - t0
    integrity = summary['runs'][0].get('integrity') or {}
    sequenced = bool(integrity) and all(v.get('sequenced') for v in integrity.values())
    figures['bag_sequenced'] = float(sequenced)
    for topic, v in integrity.items():
        figures[f'topic.{topic}.messages'] = v['messages']
        if v.get('sequenced'):
            figures[f'topic.{topic}.lost_seq'] = v['lost']
            figures[f'topic.{topic}.seq_gaps'] = v['seq_gaps']
            figures[f'topic.{topic}.missed_stamp_gaps'] = v['missed_gaps']
            figures[f'topic.{topic}.missed_periods'] = v['missed_periods']
        figures[f'topic.{topic}.stamp_gaps'] = v['gaps']
    figures['lost_total'] = float(sum(v['lost'] if v.get('sequenced') else v['missing']
                                      for v in integrity.values()))
    figures['topics_checked'] = float(len(integrity))
    for key, value in face_counters(bag).items():
        figures[f'suite.{key}'] = value
    figures['loadavg_max'] = max(loads)
    figures['loadavg_mean'] = sum(loads) / len(loads)
    if not args.keep and not args.bag_dir:
        shutil.rmtree(root, ignore_errors=True)
    else:
        figures['bag'] = str(bag)
    return figures


def suite_record_bytes() -> int:
    """Bytes of one record of the suite's cycle with the mock (0 if it cannot be built)."""
    try:
        from biped_balance.loop.ipc import RecordLayout
        from biped_balance.loop.process import suite_fields
        from biped_balance.loop.process_host import HOST_FIELDS
        from biped_common.joints import CELL_NAMES, JOINT_NAMES

        layout = RecordLayout((*HOST_FIELDS, *suite_fields(len(JOINT_NAMES), len(CELL_NAMES),
                                                           True)))
    except Exception:  # a figure, not the run
        return 0
    return int(layout.dtype.itemsize)


def targets(figures: dict, duration_s: float) -> list[tuple[str, bool | None, str]]:
    """(target, met (None: not measured), the figures compared)."""
    report_target = REPORT_TARGET_S * duration_s / LONG_S
    lost = figures.get('suite.face_records_lost')
    how = 'by the sequences' if figures.get('bag_sequenced') else \
        'by the stamps (no sequences: missed periods count as lost)'
    return [
        ('0 messages lost on every 1 kHz topic',
         figures['lost_total'] == 0 and figures['topics_checked'] > 0,
         f"lost {figures['lost_total']:g} {how} over {figures['topics_checked']:g} topics"),
        ('0 face records lost', None if lost is None else lost == 0, f'lost {lost}'),
        (f'report < {REPORT_TARGET_S:g} s per hour of bag ({report_target:.3g} s here)',
         figures['report_wall_s'] < report_target, f"{figures['report_wall_s']:.2f} s"),
    ]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='seconds recorded')
    parser.add_argument('--long', action='store_true', help=f'record {LONG_S:g} s')
    parser.add_argument('--scenario', default='pilot-slope')
    parser.add_argument('--bag-dir', default='', help='where the bag goes (kept)')
    parser.add_argument('--keep', action='store_true', help='keep the temporary bag')
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--handoff-capacity', type=int, default=HANDOFF_CAPACITY,
                        help='the suite ring\'s records (its handoff_capacity parameter, '
                        '2..100000)')
    parser.add_argument('--json', action='store_true', help='one JSON object')
    args = parser.parse_args(argv)
    if args.long:
        args.duration = LONG_S
    if not args.duration > 0:
        parser.error('--duration must be > 0')
    if not 2 <= args.handoff_capacity <= 100000:
        parser.error('--handoff-capacity must be in 2..100000')
    figures = run(args)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f'recording.{key:<40} {value:.6g}' if isinstance(value, float)
                  else f'recording.{key:<40} {value}')
    for name, met, text in targets(figures, args.duration):
        verdict = 'not measured' if met is None else 'met' if met else 'NOT met'
        print(f'target: {name}: {verdict} ({text})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
