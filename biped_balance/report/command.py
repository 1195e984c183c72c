"""The `report` and `runs` subcommands: argparse definitions and run functions."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from biped_balance.cli_support import (
    CliError,
    Command,
    Range,
    check_output_dir,
    finite_float,
    json_dumps,
    ranged_float,
)

#: The paper's |CoP| threshold of the second alignment (document.PAPER_ALIGN_THRESHOLD_M;
#: repeated so `--help` does not import scipy).
_ALIGN_THRESHOLD_M = 0.05

_BAND = Range(0.0, 0.1, 'm', lo_open=True)
_EDGE = Range(0.0, 1.0, 'm', lo_open=True)
_FORCE = Range(0.0, 1000.0, 'N', lo_open=True)
_STEP = Range(0.0, 1.0, 's', lo_open=True)


def add_report_arguments(rep: argparse.ArgumentParser) -> None:
    """Options of `report BAG [BAG ...] --out DIR`."""
    rep.add_argument('bags', nargs='+', metavar='BAG',
                     help='rosbag2 bag directories (or .mcap / .db3 files); several bags '
                     'are runs of one experiment')
    rep.add_argument('--out', required=True, metavar='DIR',
                     help='output directory, created if missing (PNG, CSV, report.md, '
                     'report.json)')
    rep.add_argument('--json', action='store_true', help='print the summary as JSON')
    rep.add_argument('--no-progress', action='store_true', help='no progress bar')
    g = rep.add_argument_group('events and metrics')
    g.add_argument('--disturbance-time', type=finite_float, metavar='S',
                   help='time of the slope change / push, s from the run start (default: '
                   'from mock/truth/ground or push, else run_info)')
    g.add_argument('--settle-band', type=ranged_float(_BAND), default=0.005, metavar='M',
                   help=f'settling band |CoP| <= M, {_BAND.text()} (default %(default)s m)')
    g.add_argument('--foot-edge', type=ranged_float(_EDGE), metavar='M',
                   help=f'foot edge |CoP x|, {_EDGE.text()} (default: run_info, else '
                   "0.06 m, the paper's)")
    g.add_argument('--foot-edge-y', type=ranged_float(_EDGE), metavar='M',
                   help=f'foot edge |CoP y|, {_EDGE.text()} (default: run_info, else 0.115 m)')
    g.add_argument('--contact-force', type=ranged_float(_FORCE), default=2.0, metavar='N',
                   help=f'a foot is in contact while its Fz >= N, {_FORCE.text()} '
                   '(default %(default)s N)')
    g.add_argument('--namespace', default=None, metavar='NS',
                   help='graph namespace of the topics (default: found from the bag)')
    a = rep.add_argument_group('alignment of several runs (Fig. 14)')
    a.add_argument('--align-time', type=finite_float, metavar='S',
                   help='the chosen time (default: 0.5 s before the earliest disturbance, '
                   "else the paper's 9.5 s)")
    a.add_argument('--align-threshold', type=ranged_float(_EDGE), default=_ALIGN_THRESHOLD_M,
                   metavar='M', help='align on the first |CoP| > M after the chosen time, '
                   f'{_EDGE.text()} (default %(default)s m)')
    a.add_argument('--grid-step', type=ranged_float(_STEP), default=0.005, metavar='S',
                   help=f'step of the aligned series, {_STEP.text()} (default %(default)s s)')


def add_runs_arguments(runs: argparse.ArgumentParser) -> None:
    """Options of `runs DIR`."""
    runs.add_argument('dir', metavar='DIR', help='directory holding bags')
    runs.add_argument('--json', action='store_true', help='print the table as JSON')
    runs.add_argument('--no-progress', action='store_true', help='no progress bar')
    runs.add_argument('--settle-band', type=ranged_float(_BAND), default=0.005, metavar='M',
                      help=f'settling band |CoP| <= M, {_BAND.text()} (default %(default)s m)')


def _bag_paths(values: list[str]) -> list[Path]:
    for text in values:
        if not text.strip():
            msg = 'an empty bag path'
            raise CliError('BAG', msg)
    return [Path(v) for v in values]


def run_report(args: argparse.Namespace) -> int:
    """Run `report`; return the exit status (bad bags: CliError, one line, exit 2)."""
    from biped_balance.report.bagio import BagError
    from biped_balance.report.document import ReportOptions, build_report
    from biped_balance.report.metrics import MetricOptions

    bags = _bag_paths(args.bags)
    out = check_output_dir('--out', args.out)
    options = ReportOptions(
        metrics=MetricOptions(settle_band_m=args.settle_band, foot_edge_x_m=args.foot_edge,
                              foot_edge_y_m=args.foot_edge_y,
                              contact_force_n=args.contact_force,
                              disturbance_time_s=args.disturbance_time),
        align_time_s=args.align_time, align_threshold_m=args.align_threshold,
        grid_step_s=args.grid_step, namespace=args.namespace)
    try:
        summary = build_report(bags, out, options, progress=not args.no_progress)
    except BagError as exc:
        raise CliError('', str(exc)) from None
    if args.json:
        print(json_dumps(summary))
        return 0
    for m in summary['runs']:
        print(f"{m['name']}: outcome {m['outcome']}, settling x "
              f"{_text(m['settling_time_x_s'], 's')}, y {_text(m['settling_time_y_s'], 's')}, "
              f"peak CoP x {_text(m['peak_cop_x_m'], 'mm', 1e3)}, y "
              f"{_text(m['peak_cop_y_m'], 'mm', 1e3)}, beyond edge "
              f"{_text(m['time_beyond_edge_x_s'], 's')}")
    exp = summary.get('experiment')
    if exp:
        print(f"{exp['runs_exceeding_foot_edge']} of {exp['runs']} runs went beyond the "
              'foot edge')
    print(f'wrote {out / "report.md"} (figures, CSV and report.json beside it)')
    return 0


def _text(value: Any, unit: str, scale: float = 1.0) -> str:
    if value is None:
        return 'unknown'
    return f'{value * scale:.4g} {unit}' if isinstance(value, float) else f'{value} {unit}'


def run_runs(args: argparse.Namespace) -> int:
    """Run `runs`; return the exit status."""
    from biped_balance.report.bagio import BagError
    from biped_balance.report.runs import format_table, list_runs

    if not args.dir.strip():
        msg = "empty path: give a directory ('.' for the current one)"
        raise CliError('DIR', msg)
    try:
        rows = list_runs(Path(args.dir), settle_band_m=args.settle_band,
                         progress=not args.no_progress)
    except BagError as exc:
        raise CliError('', str(exc)) from None
    if args.json:
        print(json_dumps({'runs': rows}))
    elif rows:
        print(format_table(rows))
    else:
        print(f'no bags in {args.dir}', file=sys.stderr)
    return 0


REPORT_COMMAND = Command(
    'report', "bags -> the paper's plots and metrics (time courses, settling, runs aligned "
    'with a 95 %% band)', add_report_arguments, run_report,
    description='Analyse rosbag2 bags (lockstep runner, balance_suite or ros2 bag record; '
    'MCAP or sqlite3; a bag cut short is read to the cut): per-run time courses and '
    'metrics, and with several bags the runs realigned as in Fig. 14 (c)(d) with their '
    'mean and 95 % band. Definitions: docs/report.md.')

RUNS_COMMAND = Command('runs', 'list a directory of bags: scenario, date, duration, outcome, '
                       'settling time of CoP x and y', add_runs_arguments, run_runs)
