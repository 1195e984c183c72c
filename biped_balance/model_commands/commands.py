"""The subcommands `simulate`, `analyze`, `lqr` and `figures`: arguments, runs, printed results."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from biped_balance.cli_support import (
    PROG,
    CliError,
    Command,
    blame,
    check_distinct,
    check_output_dir,
    check_output_file,
    finite_float,
    float_list,
    json_dumps,
    numeric_guard,
)
from biped_balance.model_commands.options import (
    LAW_OPTIONS,
    MODEL_OPTIONS,
    RANGES,
    TABLE1,
    add_law_options,
    add_model_options,
    add_preset_model_options,
    check_model,
    hint,
    law_of,
    model_params,
    ranged,
    resolve_model,
)

#: What `simulate --plot` can write (matplotlib picks the format from the suffix).
PLOT_SUFFIXES = ('.png', '.pdf', '.svg')


def _add_simulate(sim: argparse.ArgumentParser) -> None:
    add_law_options(sim, ('no-gc', 'gc', 'gc-cop'), 'gc')
    add_model_options(sim)
    run = sim.add_argument_group('run')
    run.add_argument('--onset', type=ranged('--onset'), default=0.0, metavar='S',
                     help=hint('time the slope starts, <= --duration', '--onset'))
    run.add_argument('--ramp-time', type=ranged('--ramp-time'), default=0.0, metavar='S',
                     help=hint('dT: the slope ramps linearly over this time, 0 = step',
                             '--ramp-time'))
    run.add_argument('--duration', type=finite_float, default=15.0, metavar='S',
                     help='run length; range (0, 3600] s, at most 3,600,000 steps '
                     '(default %(default)s)')
    run.add_argument('--dt', type=finite_float, default=0.001, metavar='S',
                     help='RK4 step; range (0, 0.1] s and small enough for the gains '
                     '(default %(default)s)')
    run.add_argument('--bilateral', action='store_true',
                     help='contacts never lift (the linear analysis\' assumption)')
    run.add_argument('--csv', metavar='FILE',
                     help='write the time series as CSV (its directory must exist)')
    run.add_argument('--plot', metavar='FILE', help='write a plot (.png, .pdf or .svg)')
    sim.add_argument('--json', action='store_true', help='print JSON')


def _add_analyze(ana: argparse.ArgumentParser) -> None:
    add_law_options(ana, ('no-gc', 'gc', 'gc-cop', 'both'), 'both')
    add_preset_model_options(ana)
    ana.add_argument('--json', action='store_true', help='print JSON')


def _add_lqr(lqr: argparse.ArgumentParser) -> None:
    lqr.add_argument('--state-weights', type=float_list(3, RANGES['--state-weights']),
                     default=(1000.0, 1.0, 1.0), metavar='P1,P2,P3',
                     help='diag of P on (theta, dtheta, tau_f), P1 > 0; each in range '
                     f'{RANGES["--state-weights"].text()} (default 1000,1,1)')
    lqr.add_argument('--input-weight', type=ranged('--input-weight'), default=30.0,
                     metavar='Q',
                     help=hint("Q, the weight on the LQR input v = -Kd dtheta - Kp theta + Kf "
                             "tau_f: the law's feedback part, without its gravity term",
                             '--input-weight'))
    lqr.add_argument('--law', choices=('no-gc', 'gc'), default='gc',
                     help='design for law (2) (rho = 1) or law (1) (default %(default)s)')
    lqr.add_argument('--alpha', type=ranged('--alpha'), default=TABLE1['alpha'], metavar='RAD',
                     help=hint('slope of the linearisation point', '--alpha'))
    add_model_options(lqr)
    lqr.add_argument('--json', action='store_true', help='print JSON')


def _add_figures(fig: argparse.ArgumentParser) -> None:
    fig.add_argument('--out', required=True, metavar='DIR',
                     help='output directory, created if missing (PNG, CSV, summary.md, '
                     'summary.json); refused if it holds a previous output')
    fig.add_argument('--no-progress', action='store_true',
                     help='no progress bar (there is none unless stderr is a terminal)')
    fig.add_argument('--json', action='store_true', help='print the summary as JSON')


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
        print(json_dumps(data))
        return
    flat = {k: v for k, v in data.items() if not isinstance(v, dict)}
    if flat:
        _print_mapping(flat)
    for key, value in data.items():
        if isinstance(value, dict):
            print(f'[{key}]')
            _print_mapping(value, '  ')


def _cmd_simulate(args: argparse.Namespace) -> int:
    from balance_controller.simulation import simulate
    from balance_controller.simulation.single import MAX_RECORDED_SAMPLES
    from biped_balance.figures import write_series_csv, write_series_plot
    from biped_common.model.loads import ramp_profile

    csv = None if args.csv is None else check_output_file('--csv', args.csv)
    plot = None if args.plot is None else check_output_file('--plot', args.plot,
                                                            suffixes=PLOT_SUFFIXES)
    check_distinct({'--csv': csv, '--plot': plot})
    check_model(args)
    if args.onset > args.duration:
        msg = (f'the slope would start at {args.onset:g} s, after the end of the run '
               f'(--duration {args.duration:g} s)')
        raise CliError(', '.join(blame(args, ['--onset', '--duration'])), msg)
    params = model_params(args, bilateral=args.bilateral)
    law = law_of(args, args.law)
    slope = ramp_profile(args.alpha, args.onset, args.ramp_time)
    with numeric_guard(blame(args, (*LAW_OPTIONS, *MODEL_OPTIONS, '--dt')), 'the simulation'):
        result = simulate(params, law, slope=slope, duration_s=args.duration, dt_s=args.dt,
                          record_every=None)
    every = round((result.time_s[1] - result.time_s[0]) / args.dt) if result.time_s.size > 1 else 1
    if every > 1 and (csv is not None or plot is not None):
        print(f'{PROG}: note: {round(args.duration / args.dt)} steps: the series keep every '
              f'{every}th step (at most {MAX_RECORDED_SAMPLES} samples); the summary uses '
              'every step', file=sys.stderr)
    if csv is not None:
        write_series_csv(csv, result)
    if plot is not None:
        write_series_plot(plot, result, title=f'law {args.law}, alpha {args.alpha} rad')
    _emit(dict(result.summary), args.json)
    if result.diverged:
        print(f'{PROG}: warning: the run diverged at t = {result.fall_time_s:g} s '
              '(non-finite or blown-up state): its final values are not a result',
              file=sys.stderr)
    return 0


#: Units of the analysis values as `analyze` prints them (JSON keeps the bare numbers);
#: a pair: (force-unit laws (1), (2), (22); the CoP law (20)).
ANALYSIS_UNITS: dict[str, tuple[str, str]] = {
    'rho': ('(1: gravity compensated; 0: law (1))',) * 2,
    'theta_eq': ('rad',) * 2,
    'tau_f_eq': ('N s (the integral at rest)', 'm s (the integral at rest)'),
    'p3': ('kg m^3 (I l)',) * 2,
    'p2': ('kg m^3/s (K_d l - K_f I)',) * 2,
    'p1': ('N m^2',) * 2,
    'p0': ('N m^2/s',) * 2,
    'routh_stable': ('(Routh-Hurwitz of (25), at --alpha)',) * 2,
    'eigenvalues': ('1/s',) * 2,
    'omega_0': ('rad/s (phase crossover)',) * 2,
    'abs_h_omega_0': ('s/m (|H(j omega_0)|, 1/K_f units)', 's/N (|H(j omega_0)|, 1/K_f units)'),
    'gain_margin': ('decades (-log10(K_f |H(j omega_0)|))',) * 2,
    'kf_critical': ('N m/(N s)', 'N m/(m s)'),
    'kd_with_damping': ('N m s/rad (K_d + --damping, what the analysis uses)',) * 2,
    'supervisor': ('(its check at start-up: flat ground, --damping, 1 kHz sampling)',) * 2,
}


def _with_units(data: dict[str, Any], kind: str) -> dict[str, str]:
    """The values of one law's analysis as text, each with its unit."""
    column = 1 if kind == 'gc-cop' else 0
    out = {}
    for key, value in data.items():
        unit = ANALYSIS_UNITS.get(key, ('', ''))[column]
        out[key] = f'{_fmt(value)} {unit}'.rstrip()
    return out


def _cmd_analyze(args: argparse.Namespace) -> int:
    import dataclasses

    from balance_controller.analysis import Load, analyze_law
    from balance_controller.supervisor.gains import sampling_refusal, stability_refusal

    resolve_model(args)
    check_model(args)
    params = model_params(args)
    load = Load(ground_tilt_rad=args.alpha)
    kinds = ('gc', 'no-gc') if args.law == 'both' else (args.law,)
    plane = 'frontal' if args.model == 'mock-frontal' else 'sagittal'
    out: dict[str, Any] = {}
    with numeric_guard(blame(args, (*LAW_OPTIONS, *MODEL_OPTIONS, '--damping')),
                       'the stability analysis'):
        for kind in kinds:
            # With both laws, --dalpha (law 22) applies to the compensated one only.
            use_dalpha = not (args.law == 'both' and kind == 'no-gc')
            law = law_of(args, kind, use_dalpha)
            # the supervisor's model of the loop: the drives' damping adds to K_d
            damped = dataclasses.replace(law, kd=law.kd + args.damping)
            data = analyze_law(params, damped, load).to_dict()
            data['kd_with_damping'] = damped.kd
            # exactly the supervisor's check (SupervisorConfig.stability_refusal): flat
            # ground, the damping added to K_d, the 1 kHz sampling bound
            reason = (stability_refusal(plane, law, params, damping_nms_per_rad=args.damping)
                      or sampling_refusal(plane, law, params, period_s=SUPERVISOR_PERIOD_S,
                                          damping_nms_per_rad=args.damping))
            data['supervisor'] = ('accepts the gains' if reason is None
                                  else 'refuses: ' + reason.split(': ', 1)[1])
            out[kind] = data
    header = {'model': args.model, 'damping': args.damping}
    if args.json:
        _emit({**header, **(out if len(out) > 1 else out[kinds[0]])}, True)
        return 0
    print(f'model {args.model}: M {args.body_mass:g} kg, m {args.foot_mass:g} kg, '
          f'L {args.com_distance:g} m, l {args.half_foot_length:g} m, '
          f'I {args.inertia:.4g} kg m^2; damping {args.damping:g} N m s/rad; '
          f'slope alpha {args.alpha:g} rad')
    shown = {kind: _with_units(data, kind) for kind, data in out.items()}
    _emit(shown if len(shown) > 1 else shown[kinds[0]], False)
    return 0


#: The loop period the supervisor's sampling check assumes (its control_period_s), s.
SUPERVISOR_PERIOD_S = 0.001


def _cmd_lqr(args: argparse.Namespace) -> int:
    from balance_controller.analysis import Load, lqr_gains

    check_model(args)
    if args.state_weights[0] <= 0.0:
        msg = ('the first (theta) weight must be > 0 so that theta is observable in the cost, '
               f'got {args.state_weights[0]:g}')
        raise CliError('--state-weights', msg)
    params = model_params(args)
    rho = 1.0 if args.law == 'gc' else 0.0
    options = ('--state-weights', '--input-weight', '--alpha', *MODEL_OPTIONS)
    with numeric_guard(blame(args, options), 'the LQR design'):
        result = lqr_gains(params, Load(ground_tilt_rad=args.alpha), rho, args.state_weights,
                           args.input_weight)
    _emit(result.to_dict(), args.json)
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from biped_balance.figures import generate_figures, output_names

    out = check_output_dir('--out', args.out)
    # like `run`, never overwrite: a previous output in DIR is refused before the work
    previous = [name for name in output_names() if (out / name).exists()]
    if previous:
        shown = ', '.join(previous[:3]) + (', ...' if len(previous) > 3 else '')
        msg = (f'{out} holds a previous output ({shown}); give a new directory or remove '
               'it (nothing is overwritten)')
        raise CliError('--out', msg)
    summary = generate_figures(out, progress=not args.no_progress)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'wrote figures, CSV, summary.md and summary.json (bilateral and unilateral '
              f'contacts) to {out}')
    return 0


#: The model's subcommands, in --help order.
MODEL_COMMANDS: list[Command] = [
    Command('simulate', 'one closed-loop run; prints its summary', _add_simulate,
            _cmd_simulate),
    Command('analyze', "equilibrium, Routh-Hurwitz, gain margin and the supervisor's verdict "
            "(default: the mock robot's model)", _add_analyze,
            _cmd_analyze),
    Command('lqr', 'LQR gains (Kd, Kp, Kf) on the linearised model', _add_lqr, _cmd_lqr),
    Command('figures', "regenerate the analogues of the paper's Figs. 4-9, each curve with "
            "bilateral (the paper's simulator) and unilateral contacts", _add_figures,
            _cmd_figures),
]
