"""The `biped-balance run` subcommand: a scenario through the lockstep runner, bag, plots, JSON."""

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
    config_name,
    config_path,
    json_dumps,
    numeric_guard,
    ranged_float,
)

#: --duration's stated range, s.
DURATION_RANGE = Range(0.0, 3600.0, 's', lo_open=True)

#: Runs at least this long (simulated s, all runs) show a progress bar on a terminal.
PROGRESS_MIN_S = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `run`."""
    from biped_balance.lockstep.scenarios import SCENARIOS

    parser.add_argument('--scenario', metavar='NAME',
                        help=f'built-in scenario: {", ".join(SCENARIOS)} (docs/lockstep.md); '
                        'optional with a --scenario-file that names one')
    parser.add_argument('--scenario-file', type=config_name, metavar='YAML',
                        help='YAML overriding the scenario (any run field; runs: per run)')
    parser.add_argument('--duration', type=ranged_float(DURATION_RANGE), metavar='S',
                        help=f'simulated time of each run, {DURATION_RANGE.text()} '
                        '(default: the scenario\'s)')
    parser.add_argument('--bag', metavar='DIR',
                        help='write one rosbag2 bag (MCAP) per run, DIR/<run> (must not '
                        'exist; DIR is created if needed)')
    parser.add_argument('--plot', metavar='DIR',
                        help='write PNG time courses, DIR/<run>.png (must not exist; DIR is '
                        'created if needed; may be the --bag DIR)')
    parser.add_argument('--json', action='store_true', help='print one JSON summary object')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def _bag_dirs(option: str, value: str, runs: list[str]) -> dict[str, Path]:
    """The bag directory of each run, DIR/<run>, checked before any work (none may exist)."""
    root = check_output_dir(option, value)
    return {run: check_output_dir(option, str(root / run), new=True) for run in runs}


def _plot_files(option: str, value: str, runs: list[str]) -> dict[str, Path]:
    """The PNG of each run, DIR/<run>.png, checked before any work (none may exist)."""
    root = check_output_dir(option, value)
    out = {}
    for run in runs:
        path = root / f'{run}.png'
        if path.exists():
            msg = f'{path} exists already (give a new directory; nothing is overwritten)'
            raise CliError(option, msg)
        out[run] = path
    return out


def _scenario_file(name: str) -> Path:
    """A scenario file as typed (relative to the current directory), else a config file."""
    path = Path(name)
    if path.is_file():
        return path.absolute()
    return config_path('--scenario-file', name)


def _print_summary(summary: dict[str, Any]) -> None:
    def f(x: Any, unit: str, scale: float = 1.0) -> str:
        return 'null' if x is None else f'{x * scale:+.4g} {unit}'

    print(f"[{summary['run']}] {summary['duration_s']:g} s, final state "
          f"{summary['final_state']}" + (f" (fault: {summary['fault']})"
                                         if summary['fault'] else ''))
    print(f"  final CoP x {f(summary['final_cop_x'], 'mm', 1e3)}, y "
          f"{f(summary['final_cop_y'], 'mm', 1e3)}; max |CoP x| "
          f"{f(summary['max_abs_cop_x'], 'mm', 1e3)}, |y| {f(summary['max_abs_cop_y'], 'mm', 1e3)}")
    print(f"  final ankle pitch {f(summary['final_ankle_pitch'], 'rad')}, roll "
          f"{f(summary['final_ankle_roll'], 'rad')}; contact lost: "
          f"{str(summary['contact_lost']).lower()}")
    states = ' -> '.join(f"{s['state']}@{s['t']:g}s" for s in summary['states'])
    print(f'  states: {states or "init"}')
    stages = summary['stage_us_per_tick']
    rtf = summary['realtime_factor']
    print('  us/tick: ' + ', '.join(f'{k} {v:.1f}' for k, v in stages.items() if v is not None)
          + (f'; realtime x{rtf:.2f}' if rtf else ''))


def run_command(args: argparse.Namespace) -> int:
    """Run `biped-balance run`; return the exit status."""
    from dataclasses import replace

    from biped_balance.lockstep.analysis import compare_runs
    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import load_scenario

    if args.scenario is None and args.scenario_file is None:
        raise CliError('--scenario', 'give a scenario name (or a --scenario-file naming one)')
    file = None if args.scenario_file is None else _scenario_file(args.scenario_file)
    try:
        scenario = load_scenario(args.scenario, file)
    except ValueError as exc:
        option = '--scenario-file' if file is not None else '--scenario'
        raise CliError(option, str(exc)) from None
    runs = list(scenario.runs)
    if args.duration is not None:
        runs = [replace(r, duration_s=args.duration) for r in runs]
    names = [r.name for r in runs]
    bags = {} if args.bag is None else _bag_dirs('--bag', args.bag, names)
    # the plots may go beside the bags (DIR/<run>.png next to DIR/<run>/)
    plots = {} if args.plot is None else _plot_files('--plot', args.plot, names)

    total_s = sum(r.duration_s for r in runs)
    bar = None
    if not args.no_progress and sys.stderr.isatty() and total_s >= PROGRESS_MIN_S:
        from tqdm import tqdm

        bar = tqdm(total=round(total_s * 1000), unit='tick', unit_scale=True,
                   desc=scenario.name, file=sys.stderr, leave=False)
    results = []
    runner = None
    try:
        for spec in runs:
            with numeric_guard(['--scenario-file' if file else '--scenario'],
                               f'the run {spec.name}'):
                try:
                    runner = LockstepRunner(spec, bags.get(spec.name), scenario=scenario.name)
                except ValueError as exc:
                    option = '--scenario-file' if file is not None else '--scenario'
                    raise CliError(option, f'run {spec.name}: {exc}') from None
                results.append(runner.run(None if bar is None else bar.update))
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        done = '' if runner is None else (
            f' after {runner.k / 1000:g} of {runner.spec.duration_s:g} s of run '
            f'{runner.spec.name}')
        bag = '' if runner is None or runner.bag_path is None else (
            f'; bag {runner.bag_path} closed')
        print(f'biped-balance: interrupted{done}{bag}', file=sys.stderr)
        return 130
    if bar is not None:
        bar.close()
    if plots:
        from biped_balance.lockstep.plots import plot_run

        for result in results:
            path = plots[result.spec.name]
            path.parent.mkdir(parents=True, exist_ok=True)
            plot_run(result, path)
    comparison = compare_runs(scenario.name, results)
    if args.json:
        if len(results) == 1:
            out = dict(results[0].summary)
        else:
            out = {'scenario': scenario.name,
                   'runs': {r.spec.name: r.summary for r in results}}
        if comparison:
            out['comparison'] = comparison
        print(json_dumps(out))
        return 0
    for result in results:
        _print_summary(result.summary)
    for key, value in comparison.items():
        print(f'{key}: {value}')
    if bags:
        print('bags: ' + ', '.join(str(p) for p in bags.values()))
    if plots:
        print('plots: ' + ', '.join(str(p) for p in plots.values()))
    return 0


#: The `run` subcommand, registered in biped_balance.cli.COMMANDS.
RUN_COMMAND = Command(
    'run', 'the closed loop over the real CAN path (mock, bridge, estimator, supervisor) '
    'in simulated time: a scenario, with a rosbag2 bag and plots',
    add_arguments, run_command,
    description='Run a scenario through the lockstep runner: mock robot -> python-can '
    'virtual bus -> bridge -> messages -> CoP estimator -> balance supervisor -> bridge, at '
    'a simulated 1 kHz, faster than real time and deterministic. docs/lockstep.md.')
