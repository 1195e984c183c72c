"""Command line entry point `biped-balance`: simulate, analyze, lqr, figures, report, runs."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

PROG = 'biped-balance'

#: Table 1 of the paper (and the model's stated defaults for I and m, which it omits).
TABLE1 = {
    'body_mass': 4.0,
    'com_distance': 0.15,
    'half_foot_length': 0.06,
    'theta_d': 0.0,
    'alpha': 0.1,
    'Kd': 1.25,
    'Kp': 6.0,
    'Kf': 0.075,
}


#: Internal parameter names -> the command-line flags that set them (error messages name
#: the flag the user typed, not the library's parameter).
FLAG_NAMES = {
    'dt_s': '--dt',
    'duration_s': '--duration',
    'ramp_s': '--ramp-time',
    'onset_s': '--onset',
    'body_mass_kg': '--body-mass',
    'com_distance_m': '--com-distance',
    'foot_half_length_m': '--half-foot-length',
    'body_inertia_kgm2': '--inertia',
    'foot_mass_kg': '--foot-mass',
    'kd': '--Kd',
    'kp': '--Kp',
    'kf': '--Kf',
    'theta_d_rad': '--theta-d',
    'dalpha_rad': '--dalpha',
    'ground_tilt_rad': '--alpha',
    'state_weights': '--state-weights',
    'input_weight': '--input-weight',
}
_FLAG_RE = re.compile(r'\b(' + '|'.join(sorted(FLAG_NAMES, key=len, reverse=True)) + r')\b')
_LEAD_RE = re.compile(r'^(--[A-Za-z-]+)(?: = | )')


def flag_message(reason: str) -> str:
    """Rewrite a library error so it names the command-line flags.

    ``'dt_s must be in (0, 0.1] s, got 0.0'`` -> ``'--dt: must be in (0, 0.1] s, got 0.0'``;
    other internal names in the text are replaced by their flags too.

    Args:
        reason: the one-line reason of a ValueError.

    Returns:
        The reason in the user's terms.
    """
    text = _FLAG_RE.sub(lambda m: FLAG_NAMES[m.group(1)], reason)
    if text != reason:
        lead = _LEAD_RE.match(text)
        if lead is not None and reason.split(' ', 1)[0] in FLAG_NAMES:
            text = f'{lead.group(1)}: {text[lead.end():]}'
    return text


class UsageError(Exception):
    """Bad command line input: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that reports errors on one line and exits 2 (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        msg = f'{text!r} is not a number'
        raise argparse.ArgumentTypeError(msg) from None
    if not math.isfinite(value):
        msg = f'{text!r} is not finite'
        raise argparse.ArgumentTypeError(msg)
    return value


def _weights(text: str) -> tuple[float, ...]:
    return tuple(_finite_float(part.strip()) for part in text.split(','))


def _add_model_options(parser: argparse.ArgumentParser) -> None:
    from balance_controller.model.params import DEFAULT_BODY_INERTIA_KGM2, DEFAULT_FOOT_MASS_KG

    group = parser.add_argument_group('model (Table 1; I and m are not in the paper)')
    group.add_argument('--body-mass', type=_finite_float, default=TABLE1['body_mass'],
                       metavar='KG', help='M, body mass (default %(default)s kg)')
    group.add_argument('--com-distance', type=_finite_float, default=TABLE1['com_distance'],
                       metavar='M', help='L, ankle to body CoM (default %(default)s m)')
    group.add_argument('--half-foot-length', type=_finite_float,
                       default=TABLE1['half_foot_length'], metavar='M',
                       help='l, ankle to heel/toe edge (default %(default)s m)')
    group.add_argument('--inertia', type=_finite_float, default=DEFAULT_BODY_INERTIA_KGM2,
                       metavar='KGM2', help='I, body inertia about the ankle '
                       '(default %(default)s kg m^2, >= M L^2)')
    group.add_argument('--foot-mass', type=_finite_float, default=DEFAULT_FOOT_MASS_KG,
                       metavar='KG', help='m, foot mass (default %(default)s kg)')


def _add_law_options(parser: argparse.ArgumentParser, laws: Sequence[str], default: str) -> None:
    group = parser.add_argument_group('law and load')
    group.add_argument('--law', choices=laws, default=default,
                       help='no-gc: law (1); gc: law (2)/(22); gc-cop: law (20) with K_f in '
                       'CoP units (default %(default)s)')
    group.add_argument('--Kd', type=_finite_float, default=TABLE1['Kd'],
                       help='K_d, N m s/rad (default %(default)s)')
    group.add_argument('--Kp', type=_finite_float, default=TABLE1['Kp'],
                       help='K_p, N m/rad (default %(default)s)')
    group.add_argument('--Kf', type=_finite_float, default=TABLE1['Kf'],
                       help='K_f, N m/(N s), or N m/(m s) for gc-cop (default %(default)s)')
    group.add_argument('--theta-d', type=_finite_float, default=TABLE1['theta_d'],
                       metavar='RAD', help='theta_d (default %(default)s rad)')
    group.add_argument('--dalpha', type=_finite_float, default=0.0, metavar='RAD',
                       help='compensation error of law (22) (default %(default)s rad)')
    group.add_argument('--alpha', type=_finite_float, default=TABLE1['alpha'], metavar='RAD',
                       help='slope angle of eq. (21) (default %(default)s rad)')


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description='Balance control of Ito et al. 2017: the planar '
                     'model, its stability analysis and the paper\'s simulations.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True

    sim = sub.add_parser('simulate', help='one closed-loop run; prints its summary')
    _add_law_options(sim, ('no-gc', 'gc', 'gc-cop'), 'gc')
    _add_model_options(sim)
    run = sim.add_argument_group('run')
    run.add_argument('--onset', type=_finite_float, default=0.0, metavar='S',
                     help='time the slope starts (default %(default)s s)')
    run.add_argument('--ramp-time', type=_finite_float, default=0.0, metavar='S',
                     help='dT: the slope ramps linearly over this time, 0 = step '
                     '(default %(default)s s)')
    run.add_argument('--duration', type=_finite_float, default=15.0, metavar='S',
                     help='run length (default %(default)s s)')
    run.add_argument('--dt', type=_finite_float, default=0.001, metavar='S',
                     help='RK4 step (default %(default)s s)')
    run.add_argument('--bilateral', action='store_true',
                     help='contacts never lift (the linear analysis\' assumption)')
    run.add_argument('--csv', type=Path, metavar='FILE', help='write the time series as CSV')
    run.add_argument('--plot', type=Path, metavar='FILE', help='write a PNG plot')
    sim.add_argument('--json', action='store_true', help='print JSON')

    ana = sub.add_parser('analyze', help='equilibrium, Routh-Hurwitz and gain margin')
    _add_law_options(ana, ('no-gc', 'gc', 'gc-cop', 'both'), 'both')
    _add_model_options(ana)
    ana.add_argument('--json', action='store_true', help='print JSON')

    lqr = sub.add_parser('lqr', help='LQR gains (Kd, Kp, Kf) on the linearised model')
    lqr.add_argument('--state-weights', type=_weights, default=(1000.0, 1.0, 1.0),
                     metavar='P1,P2,P3', help='diag of P on (theta, dtheta, tau_f) '
                     '(default 1000,1,1)')
    lqr.add_argument('--input-weight', type=_finite_float, default=30.0, metavar='Q',
                     help="Q, the weight on the LQR input v = -Kd dtheta - Kp theta + Kf "
                     "tau_f: the law's feedback part, without its gravity term "
                     '(default %(default)s)')
    lqr.add_argument('--law', choices=('no-gc', 'gc'), default='gc',
                     help='design for law (2) (rho = 1) or law (1) (default %(default)s)')
    lqr.add_argument('--alpha', type=_finite_float, default=TABLE1['alpha'], metavar='RAD',
                     help='slope of the linearisation point (default %(default)s rad)')
    _add_model_options(lqr)
    lqr.add_argument('--json', action='store_true', help='print JSON')

    fig = sub.add_parser('figures', help="regenerate the analogues of the paper's Figs. 4-9, "
                         'each curve with bilateral (the paper\'s simulator) and unilateral '
                         'contacts')
    fig.add_argument('--out', type=Path, required=True, metavar='DIR',
                     help='output directory (PNG, CSV, summary.md, summary.json)')
    fig.add_argument('--no-progress', action='store_true', help='no progress bar')
    fig.add_argument('--json', action='store_true', help='print the summary as JSON')

    from biped_balance.report.command import add_report_parser, add_runs_parser

    add_report_parser(sub)
    add_runs_parser(sub)
    return parser


def _params(args: argparse.Namespace, bilateral: bool = False) -> Any:
    from balance_controller.model.params import PlaneParams

    return PlaneParams(
        body_mass_kg=args.body_mass,
        com_distance_m=args.com_distance,
        body_inertia_kgm2=args.inertia,
        foot_mass_kg=args.foot_mass,
        foot_half_length_m=args.half_foot_length,
        bilateral_contact=bilateral,
    )


def _law(args: argparse.Namespace, kind: str, use_dalpha: bool = True) -> Any:
    from balance_controller.control_law.laws import BalanceLaw

    return BalanceLaw(kind=kind, kd=args.Kd, kp=args.Kp, kf=args.Kf,
                      theta_d_rad=args.theta_d, dalpha_rad=args.dalpha if use_dalpha else 0.0)


def _fmt(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value).lower() if isinstance(value, bool) else 'none'
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, (list, tuple)) and len(v) == 2 for v in value):
            return ', '.join(f'{re:.6g}{im:+.6g}j' for re, im in value)  # (re, im) pairs
        return ' '.join(_fmt(v) for v in value)
    return str(value)


def _print_mapping(data: dict[str, Any], indent: str = '') -> None:
    width = max(len(k) for k in data)
    for key, value in data.items():
        print(f'{indent}{key:<{width}}  {_fmt(value)}')


def _emit(data: dict[str, Any], as_json: bool) -> None:
    if as_json:
        from biped_balance.figures import json_safe

        print(json.dumps(json_safe(data)))
        return
    flat = {k: v for k, v in data.items() if not isinstance(v, dict)}
    if flat:
        _print_mapping(flat)
    for key, value in data.items():
        if isinstance(value, dict):
            print(f'[{key}]')
            _print_mapping(value, '  ')


def _cmd_simulate(args: argparse.Namespace) -> int:
    from balance_controller.model.loads import ramp_profile
    from balance_controller.simulation import simulate
    from balance_controller.simulation.single import MAX_RECORDED_SAMPLES
    from biped_balance.figures import write_series_csv, write_series_plot

    params = _params(args, bilateral=args.bilateral)
    law = _law(args, args.law)
    if args.onset < 0.0:
        msg = f'--onset: must be >= 0, got {args.onset}'
        raise ValueError(msg)
    slope = ramp_profile(args.alpha, args.onset, args.ramp_time)
    result = simulate(params, law, slope=slope, duration_s=args.duration, dt_s=args.dt,
                      record_every=None)
    every = round((result.time_s[1] - result.time_s[0]) / args.dt) if result.time_s.size > 1 else 1
    if every > 1 and (args.csv is not None or args.plot is not None):
        print(f'{PROG}: note: {round(args.duration / args.dt)} steps: the series keep every '
              f'{every}th step (at most {MAX_RECORDED_SAMPLES} samples); the summary uses '
              'every step', file=sys.stderr)
    if args.csv is not None:
        write_series_csv(args.csv, result)
    if args.plot is not None:
        write_series_plot(args.plot, result, title=f'law {args.law}, alpha {args.alpha} rad')
    _emit(dict(result.summary), args.json)
    if result.diverged:
        print(f'{PROG}: warning: the run diverged at t = {result.fall_time_s:g} s '
              '(non-finite or blown-up state): its final values are not a result',
              file=sys.stderr)
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from balance_controller.analysis import Load, analyze_law

    params = _params(args)
    load = Load(ground_tilt_rad=args.alpha)
    kinds = ('gc', 'no-gc') if args.law == 'both' else (args.law,)
    out: dict[str, Any] = {}
    for kind in kinds:
        # With both laws, --dalpha (law 22) applies to the compensated one only.
        use_dalpha = not (args.law == 'both' and kind == 'no-gc')
        out[kind] = analyze_law(params, _law(args, kind, use_dalpha), load).to_dict()
    _emit(out if len(out) > 1 else out[kinds[0]], args.json)
    return 0


def _cmd_lqr(args: argparse.Namespace) -> int:
    from balance_controller.analysis import Load, lqr_gains

    params = _params(args)
    rho = 1.0 if args.law == 'gc' else 0.0
    result = lqr_gains(params, Load(ground_tilt_rad=args.alpha), rho, args.state_weights,
                       args.input_weight)
    _emit(result.to_dict(), args.json)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from biped_balance.figures import generate_figures

    summary = generate_figures(args.out, progress=not args.no_progress)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'wrote figures, CSV, summary.md and summary.json (bilateral and unilateral '
              f'contacts) to {args.out}')
    return 0


_COMMANDS = {
    'simulate': _cmd_simulate,
    'analyze': _cmd_analyze,
    'lqr': _cmd_lqr,
    'figures': _cmd_figures,
    'report': lambda args: _report_command('run_report', args),
    'runs': lambda args: _report_command('run_runs', args),
}


def _report_command(name: str, args: argparse.Namespace) -> int:
    from biped_balance.report import command

    return getattr(command, name)(args)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (2 on bad input, with a one-line reason).

    Args:
        argv: arguments without the program name (default sys.argv[1:]).

    Returns:
        0 on success, 2 on bad input (and on MemoryError), with a one-line reason.
    """
    try:
        args = _build_parser().parse_args(argv)
        return _COMMANDS[args.command](args)
    except UsageError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'{PROG}: error: {reason}', file=sys.stderr)
        return 2
    except ValueError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        reason = flag_message(reason)
        print(f'{PROG}: error: {reason}', file=sys.stderr)
        return 2
    except OSError as exc:
        name = f' {exc.filename}' if exc.filename else ''
        print(f'{PROG}: error: cannot write{name}: {exc.strerror or exc}', file=sys.stderr)
        return 2
    except MemoryError:
        print(f'{PROG}: error: out of memory (reduce --duration or use a larger --dt)',
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
