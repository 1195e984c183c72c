"""The `report` and `runs` subcommands: argparse definitions and run functions."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

#: The paper's |CoP| threshold of the second alignment (document.PAPER_ALIGN_THRESHOLD_M;
#: repeated so `--help` does not import numpy and scipy).
_ALIGN_THRESHOLD_M = 0.05


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        msg = f'{text!r} is not a number'
        raise argparse.ArgumentTypeError(msg) from None
    if not math.isfinite(value):
        msg = f'{text!r} is not finite'
        raise argparse.ArgumentTypeError(msg)
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        msg = f'must be > 0, got {text}'
        raise argparse.ArgumentTypeError(msg)
    return value


def _path(text: str) -> Path:
    if not text.strip():
        msg = 'an empty path'
        raise argparse.ArgumentTypeError(msg)
    return Path(text)


def add_report_parser(sub: Any) -> None:
    """Register `report BAG [BAG ...] --out DIR` on a subparsers object."""
    rep = sub.add_parser('report', help="bags -> the paper's plots and metrics "
                         '(time courses, settling, aligned runs with a 95 %% band)')
    rep.add_argument('bags', nargs='+', type=_path, metavar='BAG',
                     help='rosbag2 bag directories (or .mcap / .db3 files); several bags '
                     'are runs of one experiment')
    rep.add_argument('--out', type=_path, required=True, metavar='DIR',
                     help='output directory (PNG, CSV, report.md, report.json)')
    rep.add_argument('--json', action='store_true', help='print the summary as JSON')
    rep.add_argument('--no-progress', action='store_true', help='no progress bar')
    g = rep.add_argument_group('events and metrics')
    g.add_argument('--disturbance-time', type=_number, metavar='S',
                   help='time of the slope change / push, s from the run start (default: '
                   'from mock/truth/ground or push, else run_info)')
    g.add_argument('--settle-band', type=_positive, default=0.005, metavar='M',
                   help='settling band |CoP| <= M (default %(default)s m)')
    g.add_argument('--foot-edge', type=_positive, metavar='M',
                   help='foot edge |CoP x| (default: run_info, else 0.06 m, the paper\'s)')
    g.add_argument('--foot-edge-y', type=_positive, metavar='M',
                   help='foot edge |CoP y| (default: run_info, else 0.115 m)')
    g.add_argument('--contact-force', type=_positive, default=2.0, metavar='N',
                   help='a foot is in contact while its Fz >= N (default %(default)s N)')
    g.add_argument('--namespace', default=None, metavar='NS',
                   help='graph namespace of the topics (default: found from the bag)')
    a = rep.add_argument_group('alignment of several runs (Fig. 14)')
    a.add_argument('--align-time', type=_number, metavar='S',
                   help='the chosen time (default: 0.5 s before the earliest disturbance, '
                   "else the paper's 9.5 s)")
    a.add_argument('--align-threshold', type=_positive, default=_ALIGN_THRESHOLD_M,
                   metavar='M', help='align on the first |CoP| > M after the chosen time '
                   '(default %(default)s m)')
    a.add_argument('--grid-step', type=_positive, default=0.005, metavar='S',
                   help='step of the aligned series (default %(default)s s)')


def add_runs_parser(sub: Any) -> None:
    """Register `runs DIR` on a subparsers object."""
    runs = sub.add_parser('runs', help='list a directory of bags: scenario, date, duration, '
                          'outcome, settling time')
    runs.add_argument('dir', type=_path, metavar='DIR', help='directory holding bags')
    runs.add_argument('--json', action='store_true', help='print the table as JSON')
    runs.add_argument('--no-progress', action='store_true', help='no progress bar')
    runs.add_argument('--settle-band', type=_positive, default=0.005, metavar='M',
                      help='settling band |CoP| <= M (default %(default)s m)')


def run_report(args: argparse.Namespace) -> int:
    """Run `report`; return the exit status."""
    from biped_balance.report.document import ReportOptions, build_report
    from biped_balance.report.metrics import MetricOptions

    out = args.out
    if out.exists() and not out.is_dir():
        msg = f'--out: {out} exists and is not a directory'
        raise ValueError(msg)
    options = ReportOptions(
        metrics=MetricOptions(settle_band_m=args.settle_band, foot_edge_x_m=args.foot_edge,
                              foot_edge_y_m=args.foot_edge_y,
                              contact_force_n=args.contact_force,
                              disturbance_time_s=args.disturbance_time),
        align_time_s=args.align_time, align_threshold_m=args.align_threshold,
        grid_step_s=args.grid_step, namespace=args.namespace)
    summary = build_report(args.bags, out, options, progress=not args.no_progress)
    if args.json:
        print(json.dumps(summary))
        return 0
    for m in summary['runs']:
        print(f"{m['name']}: outcome {m['outcome']}, settling x "
              f"{_text(m['settling_time_x_s'])} s, peak CoP x {_text(m['peak_cop_x_m'])} m, "
              f"beyond edge {_text(m['time_beyond_edge_x_s'])} s")
    exp = summary.get('experiment')
    if exp:
        print(f"{exp['runs_exceeding_foot_edge']} of {exp['runs']} runs went beyond the "
              'foot edge')
    print(f'wrote {out / "report.md"} (figures, CSV and report.json beside it)')
    return 0


def _text(value: Any) -> str:
    if value is None:
        return 'unknown'
    return f'{value:.4g}' if isinstance(value, float) else str(value)


def run_runs(args: argparse.Namespace) -> int:
    """Run `runs`; return the exit status."""
    from biped_balance.report.document import json_ready
    from biped_balance.report.runs import format_table, list_runs

    rows = list_runs(args.dir, settle_band_m=args.settle_band,
                     progress=not args.no_progress)
    if args.json:
        print(json.dumps(json_ready(rows)))
    elif rows:
        print(format_table(rows))
    else:
        print(f'no bags in {args.dir}', file=sys.stderr)
    return 0
