"""Command line entry point `biped-balance`: simulate, analyze, lqr, figures, report, runs."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from typing import Any

from biped_balance.cli_support import (
    CliError,
    Command,
    Parser,
    Range,
    blame,
    check_distinct,
    check_output_dir,
    check_output_file,
    finite_float,
    float_list,
    given,
    json_dumps,
    numeric_guard,
    ranged_float,
)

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


#: Stated ranges of the numeric options, in their --help and in docs/cli.md. Beyond them a
#: value is physically meaningless for a small biped (or numerically unsolvable), so it is
#: refused before any work. Cross-option rules are in `_check_model` and `_cmd_simulate`.
RANGES: dict[str, Range] = {
    '--body-mass': Range(0.01, 1000.0, 'kg'),
    '--com-distance': Range(0.01, 10.0, 'm'),
    '--half-foot-length': Range(0.001, 1.0, 'm'),
    '--inertia': Range(0.0, 1e6, 'kg m^2', lo_open=True),
    '--foot-mass': Range(0.0, 100.0, 'kg'),
    '--Kd': Range(0.0, 1e4, 'N m s/rad'),
    '--Kp': Range(0.0, 1e4, 'N m/rad'),
    '--Kf': Range(0.0, 1e4),
    '--theta-d': Range(-1.2, 1.2, 'rad'),
    '--dalpha': Range(-math.pi / 4, math.pi / 4, 'rad'),
    '--alpha': Range(-math.pi / 4, math.pi / 4, 'rad'),
    '--onset': Range(0.0, 3600.0, 's'),
    '--ramp-time': Range(0.0, 3600.0, 's'),
    '--state-weights': Range(0.0, 1e8),
    '--input-weight': Range(1e-6, 1e8),
    '--damping': Range(0.0, 100.0, 'N m s/rad'),
}

#: `analyze --model` presets: the mock robot's planes (what `run` simulates and its
#: supervisor checks the gains on) and the paper's Table 1 model (Sec. 3's simulations).
MODEL_PRESETS = ('mock', 'mock-frontal', 'paper')

#: The model options a preset fills, and the PlaneParams field of each.
MODEL_FIELDS = {'body_mass': 'body_mass_kg', 'com_distance': 'com_distance_m',
                'half_foot_length': 'foot_half_length_m', 'inertia': 'body_inertia_kgm2',
                'foot_mass': 'foot_mass_kg'}

#: What `simulate --plot` can write (matplotlib picks the format from the suffix).
PLOT_SUFFIXES = ('.png', '.pdf', '.svg')

#: I may be at most this many times M L^2 (a uniform rod from the ankle to 2 L has 4/3).
INERTIA_FACTOR_MAX = 10.0

#: The model options, which every numerical failure of simulate, analyze and lqr may be due to.
MODEL_OPTIONS = ('--body-mass', '--com-distance', '--half-foot-length', '--inertia',
                 '--foot-mass')
LAW_OPTIONS = ('--Kd', '--Kp', '--Kf', '--theta-d', '--dalpha', '--alpha')


def _ranged(flag: str) -> Any:
    return ranged_float(RANGES[flag])


def _h(text: str, flag: str) -> str:
    """Help text with the option's stated range and its default."""
    return f'{text}; range {RANGES[flag].text()} (default %(default)s)'


def _add_model_options(parser: argparse.ArgumentParser) -> None:
    from biped_common.model.params import DEFAULT_BODY_INERTIA_KGM2, DEFAULT_FOOT_MASS_KG

    group = parser.add_argument_group('model (Table 1; I and m are not in the paper)')
    group.add_argument('--body-mass', type=_ranged('--body-mass'), default=TABLE1['body_mass'],
                       metavar='KG', help=_h('M, body mass', '--body-mass'))
    group.add_argument('--com-distance', type=_ranged('--com-distance'),
                       default=TABLE1['com_distance'], metavar='M',
                       help=_h('L, ankle to body CoM', '--com-distance'))
    group.add_argument('--half-foot-length', type=_ranged('--half-foot-length'),
                       default=TABLE1['half_foot_length'], metavar='M',
                       help=_h('l, ankle to heel/toe edge, < L (the foot is shorter than '
                               'the robot)', '--half-foot-length'))
    group.add_argument('--inertia', type=_ranged('--inertia'),
                       default=DEFAULT_BODY_INERTIA_KGM2, metavar='KGM2',
                       help=_h(f'I, body inertia about the ankle, in [M L^2, '
                               f'{INERTIA_FACTOR_MAX:g} M L^2]', '--inertia'))
    group.add_argument('--foot-mass', type=_ranged('--foot-mass'), default=DEFAULT_FOOT_MASS_KG,
                       metavar='KG', help=_h('m, foot mass, <= M', '--foot-mass'))


def _add_preset_model_options(parser: argparse.ArgumentParser) -> None:
    """The model options of `analyze`: a --model preset, each value overridable, --damping."""
    group = parser.add_argument_group(
        'model (default: the mock robot\'s sagittal plane, the one `run` simulates and its '
        'supervisor checks the gains on)')
    group.add_argument('--model', choices=MODEL_PRESETS, default='mock',
                       help='mock: the mock robot\'s sagittal plane (M 3.62 kg, m 0.5 kg, '
                       'L 0.15 m, l 0.07 m, I 0.0987 kg m^2 with the motors\' rotors); '
                       'mock-frontal: its frontal plane (l 0.115 m, I 0.124 kg m^2); '
                       'paper: Table 1 (M 4 kg, L 0.15 m, l 0.06 m; I 0.15 kg m^2, m 0.12 kg '
                       'stated defaults) (default %(default)s)')
    for flag, dest, metavar, text in (
            ('--body-mass', 'body_mass', 'KG', 'M, body mass'),
            ('--com-distance', 'com_distance', 'M', 'L, ankle to body CoM'),
            ('--half-foot-length', 'half_foot_length', 'M',
             'l, ankle to heel/toe edge, < L'),
            ('--inertia', 'inertia', 'KGM2',
             f'I, body inertia about the ankle, in [M L^2, {INERTIA_FACTOR_MAX:g} M L^2]'),
            ('--foot-mass', 'foot_mass', 'KG', 'm, foot mass, <= M')):
        group.add_argument(flag, dest=dest, type=_ranged(flag), default=None, metavar=metavar,
                           help=f"{text}; range {RANGES[flag].text()} (default: the "
                           "--model's)")
    group.add_argument('--damping', type=_ranged('--damping'), default=None, metavar='NMS',
                       help="the drives' viscous damping of the plane, added to K_d as the "
                       "supervisor's check does; range "
                       f"{RANGES['--damping'].text()} (default: {DEFAULT_DAMPING_TEXT})")


#: --damping's default per preset, N m s/rad (the supervisor's plant_damping_nms_per_rad:
#: two ankles x the mock's identified 0.15 N m s/rad; the paper's model has no friction).
DEFAULT_DAMPING_TEXT = '0.3 for the mock models (two ankles x 0.15), 0 for paper'


def preset_params(name: str) -> Any:
    """The PlaneParams of a --model preset (ankle on the sole: the paper's linearisation).

    Args:
        name: one of MODEL_PRESETS.

    Returns:
        The plane's parameters.
    """
    import dataclasses

    from biped_common.model.params import PlaneParams

    if name == 'paper':
        return PlaneParams(body_mass_kg=TABLE1['body_mass'],
                           com_distance_m=TABLE1['com_distance'],
                           foot_half_length_m=TABLE1['half_foot_length'])
    from hardware_bridge.mock.config import DEFAULT_JOINTS, MotorParams, RobotParams
    from hardware_bridge.mock.physics import RobotPhysics

    plane = 'frontal' if name == 'mock-frontal' else 'sagittal'
    params = RobotPhysics(RobotParams(), MotorParams(), dict(DEFAULT_JOINTS)).plane_params[plane]
    return dataclasses.replace(params, ankle_height_m=0.0)


def preset_damping(name: str) -> float:
    """--damping's default for a --model preset, N m s/rad."""
    if name == 'paper':
        return 0.0
    from balance_controller.supervisor.config import DEFAULT_PLANT_DAMPING_NMS_PER_RAD

    return DEFAULT_PLANT_DAMPING_NMS_PER_RAD


def _resolve_model(args: argparse.Namespace) -> None:
    """Fill the model options the user did not give from the --model preset."""
    base = preset_params(args.model)
    for dest, field_name in MODEL_FIELDS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, getattr(base, field_name))
    if args.damping is None:
        args.damping = preset_damping(args.model)


def _add_law_options(parser: argparse.ArgumentParser, laws: Sequence[str], default: str) -> None:
    group = parser.add_argument_group('law and load')
    group.add_argument('--law', choices=laws, default=default,
                       help='no-gc: law (1); gc: law (2)/(22); gc-cop: law (20) with K_f in '
                       'CoP units (default %(default)s)')
    group.add_argument('--Kd', type=_ranged('--Kd'), default=TABLE1['Kd'],
                       help=_h('K_d', '--Kd'))
    group.add_argument('--Kp', type=_ranged('--Kp'), default=TABLE1['Kp'],
                       help=_h('K_p', '--Kp'))
    group.add_argument('--Kf', type=_ranged('--Kf'), default=TABLE1['Kf'],
                       help=_h('K_f, N m/(N s), or N m/(m s) for gc-cop', '--Kf'))
    group.add_argument('--theta-d', type=_ranged('--theta-d'), default=TABLE1['theta_d'],
                       metavar='RAD', help=_h('theta_d (within the fall angle)', '--theta-d'))
    group.add_argument('--dalpha', type=_ranged('--dalpha'), default=0.0, metavar='RAD',
                       help=_h('compensation error of law (22)', '--dalpha'))
    group.add_argument('--alpha', type=_ranged('--alpha'), default=TABLE1['alpha'],
                       metavar='RAD', help=_h('slope angle of eq. (21)', '--alpha'))


def _add_simulate(sim: argparse.ArgumentParser) -> None:
    _add_law_options(sim, ('no-gc', 'gc', 'gc-cop'), 'gc')
    _add_model_options(sim)
    run = sim.add_argument_group('run')
    run.add_argument('--onset', type=_ranged('--onset'), default=0.0, metavar='S',
                     help=_h('time the slope starts, <= --duration', '--onset'))
    run.add_argument('--ramp-time', type=_ranged('--ramp-time'), default=0.0, metavar='S',
                     help=_h('dT: the slope ramps linearly over this time, 0 = step',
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
    _add_law_options(ana, ('no-gc', 'gc', 'gc-cop', 'both'), 'both')
    _add_preset_model_options(ana)
    ana.add_argument('--json', action='store_true', help='print JSON')


def _add_lqr(lqr: argparse.ArgumentParser) -> None:
    lqr.add_argument('--state-weights', type=float_list(3, RANGES['--state-weights']),
                     default=(1000.0, 1.0, 1.0), metavar='P1,P2,P3',
                     help='diag of P on (theta, dtheta, tau_f), P1 > 0; each in range '
                     f'{RANGES["--state-weights"].text()} (default 1000,1,1)')
    lqr.add_argument('--input-weight', type=_ranged('--input-weight'), default=30.0,
                     metavar='Q',
                     help=_h("Q, the weight on the LQR input v = -Kd dtheta - Kp theta + Kf "
                             "tau_f: the law's feedback part, without its gravity term",
                             '--input-weight'))
    lqr.add_argument('--law', choices=('no-gc', 'gc'), default='gc',
                     help='design for law (2) (rho = 1) or law (1) (default %(default)s)')
    lqr.add_argument('--alpha', type=_ranged('--alpha'), default=TABLE1['alpha'], metavar='RAD',
                     help=_h('slope of the linearisation point', '--alpha'))
    _add_model_options(lqr)
    lqr.add_argument('--json', action='store_true', help='print JSON')


def _add_figures(fig: argparse.ArgumentParser) -> None:
    fig.add_argument('--out', required=True, metavar='DIR',
                     help='output directory, created if missing (PNG, CSV, summary.md, '
                     'summary.json); refused if it holds a previous output')
    fig.add_argument('--no-progress', action='store_true',
                     help='no progress bar (there is none unless stderr is a terminal)')
    fig.add_argument('--json', action='store_true', help='print the summary as JSON')


def _check_model(args: argparse.Namespace) -> None:
    """Cross-option rules of the model, naming an option the user gave where one is at fault.

    Raises:
        CliError: I outside [M L^2, 10 M L^2], l >= L, or m > M.
    """
    mass, dist, inertia = args.body_mass, args.com_distance, args.inertia
    point = mass * dist**2
    lo, hi = point * (1.0 - 1e-12), INERTIA_FACTOR_MAX * point
    if not lo <= inertia <= hi:
        span = f'[M L^2, {INERTIA_FACTOR_MAX:g} M L^2] = [{point:.4g}, {hi:.4g}] kg m^2'
        if '--inertia' in given(args):
            msg = (f'{inertia:g} kg m^2 is outside {span} for M = {mass:g} kg and '
                   f'L = {dist:g} m (M L^2: a point mass at the CoM)')
            raise CliError('--inertia', msg)
        msg = (f'M = {mass:g} kg and L = {dist:g} m put the default --inertia '
               f'{inertia:g} kg m^2 outside {span}; give --inertia in that range')
        raise CliError(', '.join(blame(args, ['--body-mass', '--com-distance'])), msg)
    if args.half_foot_length >= dist:
        msg = (f'l = {args.half_foot_length:g} m (--half-foot-length) is not shorter than '
               f'L = {dist:g} m (--com-distance): the foot (2 l) would be longer than the '
               'robot (about 2 L tall)')
        raise CliError(', '.join(blame(args, ['--half-foot-length', '--com-distance'])), msg)
    if args.foot_mass > mass:
        default = '' if '--foot-mass' in given(args) else ', the default --foot-mass'
        msg = (f'the foot (m = {args.foot_mass:g} kg{default}) is heavier than the body '
               f'(M = {mass:g} kg); give --foot-mass <= {mass:g}')
        raise CliError(', '.join(blame(args, ['--foot-mass', '--body-mass'])), msg)


def _build_parser(commands: Sequence[Command] | None = None) -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description='Balance control of Ito et al. 2017: the planar '
                    'model, its stability analysis and the paper\'s simulations.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=Parser)
    sub.required = True
    for command in COMMANDS if commands is None else commands:
        # help is %-formatted by argparse (95 %% band), a description is printed as it is
        cmd = sub.add_parser(command.name, help=command.help,
                             description=command.description or command.help.replace('%%', '%'))
        command.add_arguments(cmd)
        cmd.set_defaults(run_command=command.run)
    return parser


def _params(args: argparse.Namespace, bilateral: bool = False) -> Any:
    from biped_common.model.params import PlaneParams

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
    _check_model(args)
    if args.onset > args.duration:
        msg = (f'the slope would start at {args.onset:g} s, after the end of the run '
               f'(--duration {args.duration:g} s)')
        raise CliError(', '.join(blame(args, ['--onset', '--duration'])), msg)
    params = _params(args, bilateral=args.bilateral)
    law = _law(args, args.law)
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

    _resolve_model(args)
    _check_model(args)
    params = _params(args)
    load = Load(ground_tilt_rad=args.alpha)
    kinds = ('gc', 'no-gc') if args.law == 'both' else (args.law,)
    plane = 'frontal' if args.model == 'mock-frontal' else 'sagittal'
    out: dict[str, Any] = {}
    with numeric_guard(blame(args, (*LAW_OPTIONS, *MODEL_OPTIONS, '--damping')),
                       'the stability analysis'):
        for kind in kinds:
            # With both laws, --dalpha (law 22) applies to the compensated one only.
            use_dalpha = not (args.law == 'both' and kind == 'no-gc')
            law = _law(args, kind, use_dalpha)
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

    _check_model(args)
    if args.state_weights[0] <= 0.0:
        msg = ('the first (theta) weight must be > 0 so that theta is observable in the cost, '
               f'got {args.state_weights[0]:g}')
        raise CliError('--state-weights', msg)
    params = _params(args)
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


#: The subcommands, in --help order. A new one is one entry: a `Command(name, help,
#: add_arguments, run)` built in its own module (e.g. `biped_balance.lockstep`), appended
#: here; it reuses `biped_balance.cli_support` for its options, paths and JSON.
COMMANDS: list[Command] = [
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
from biped_balance.lockstep.cli import RUN_COMMAND  # noqa: E402  (the `run` subcommand)

COMMANDS.append(RUN_COMMAND)

from biped_balance.report.command import REPORT_COMMAND, RUNS_COMMAND  # noqa: E402

COMMANDS += [REPORT_COMMAND, RUNS_COMMAND]

from biped_balance.lab.replay_command import replay_command  # noqa: E402
from biped_balance.lab.tune_command import TUNE_COMMAND  # noqa: E402

COMMANDS += [TUNE_COMMAND, replay_command()]


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (2 on bad input, with a one-line reason).

    Args:
        argv: arguments without the program name (default sys.argv[1:]).

    Returns:
        0 on success, 2 on bad input (and on MemoryError), with a one-line reason.
    """
    try:
        args = _build_parser().parse_args(argv)
        return args.run_command(args)
    except CliError as exc:
        print(f'{PROG}: error: {_one_line(exc)}', file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f'{PROG}: error: {flag_message(_one_line(exc))}', file=sys.stderr)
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
