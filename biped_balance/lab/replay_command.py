"""The `replay` subcommand: its arguments, the printed comparison, the exit code."""

from __future__ import annotations

from typing import Any

from biped_balance.lab.replay import ReplayError, plot_difference, replay_bag


def _add_replay_arguments(rep: Any) -> None:
    rep.add_argument('bag', metavar='BAG',
                     help='a rosbag2 bag (lockstep runner, balance_suite or ros2 bag record; '
                     'MCAP or sqlite3; a bag cut short replays to the cut)')
    rep.add_argument('--params', metavar='FILE',
                     help='a balance parameters YAML (biped-balance tune output, '
                     'config/balance.yaml layout) replacing the recorded gains / model; '
                     'default: the recorded parameters (run_info)')
    rep.add_argument('--plot', metavar='FILE',
                     help='write the recorded and replayed plane torques and their '
                     'difference (.png, .pdf or .svg)')
    rep.add_argument('--json', action='store_true', help='print the summary as JSON')


def _run_replay(args: Any) -> int:
    from biped_balance.cli_support import CliError, check_output_file, json_dumps

    plot = None if args.plot is None else check_output_file(
        '--plot', args.plot, suffixes=('.png', '.pdf', '.svg'))
    try:
        result = replay_bag(args.bag, args.params)
    except ReplayError as exc:
        option = '--params' if args.params and str(args.params) in str(exc) else 'BAG'
        raise CliError(option, str(exc)) from None
    summary = result.summary()
    if plot is not None:
        plot_difference(result, plot, title=f'replay of {args.bag} ({result.parameters})')
        summary['plot'] = str(plot)
    if args.json:
        print(json_dumps(summary))
        return 0 if args.params or result.identical else 1
    cut = ' (cut short: replayed to the cut)' if result.truncated else ''
    print(f'{args.bag}: {result.samples} samples{cut}, {summary["compared"]} commands '
          f'compared over {summary["duration_s"]:.3f} s; parameters: {result.parameters}')
    if result.incomplete:
        print(f'  {result.incomplete} incomplete samples dropped (a message missing)')
    if result.gaps:
        print(f'  {result.gaps} stamp gaps > 1.5 periods (periods the cycle did not run, '
              'or the bag lost)')
    if result.identical:
        print('  commands bit-identical to the recorded ones'
              + ('' if result.exact_inputs else ' (clock not known: stamps as ns / 1e9)'))
    else:
        print(f'  {summary["differing_commands"]} commands differ, the first at '
              f'{result.first_difference_s:.3f} s; max |difference| '
              f'{summary["max_abs_difference_nm"]:.6g} N·m')
        for name, v in summary['per_joint'].items():
            print(f'    {name:<18} max {v["max_abs_nm"]:.6g} N·m, rms {v["rms_nm"]:.6g} N·m')
    print(f'  CoP estimate {"bit-identical" if summary["cop_identical"] else "differs"}')
    states = lambda seq: ' -> '.join(f'{s}@{t:.3f}s' for t, s in seq)  # noqa: E731
    print(f'  states recorded: {states(result.states_recorded)}')
    print(f'  states replayed: {states(result.states_replayed)}')
    for w in result.warnings:
        print(f'  warning: {w}')
    if plot is not None:
        print(f'plot: {plot}')
    # with the recorded parameters a difference is a regression: exit 1
    return 0 if args.params or result.identical else 1


def replay_command() -> Any:
    """The `replay` subcommand."""
    from biped_balance.cli_support import Command

    return Command('replay', "a bag's sensor stream through the control cycle offline "
                   '(open loop), its commands compared with the recorded ones',
                   _add_replay_arguments, _run_replay)
