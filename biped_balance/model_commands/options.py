"""The model and law options of `simulate`, `analyze`, `lqr`: Table 1, presets, ranges, checks."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

from biped_balance.cli_support import (
    CliError,
    Range,
    blame,
    given,
    ranged_float,
)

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


#: Stated ranges of the numeric options, in their --help and in docs/cli.md. Beyond them a
#: value is physically meaningless for a small biped (or numerically unsolvable), so it is
#: refused before any work. Cross-option rules are in `check_model` and `_cmd_simulate`.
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


#: I may be at most this many times M L^2 (a uniform rod from the ankle to 2 L has 4/3).
INERTIA_FACTOR_MAX = 10.0


#: The model options, which every numerical failure of simulate, analyze and lqr may be due to.
MODEL_OPTIONS = ('--body-mass', '--com-distance', '--half-foot-length', '--inertia',
                 '--foot-mass')


LAW_OPTIONS = ('--Kd', '--Kp', '--Kf', '--theta-d', '--dalpha', '--alpha')


def ranged(flag: str) -> Any:
    """The argparse type of one option: a float inside its `RANGES` entry."""
    return ranged_float(RANGES[flag])


def hint(text: str, flag: str) -> str:
    """Help text with the option's stated range and its default."""
    return f'{text}; range {RANGES[flag].text()} (default %(default)s)'


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """Add the model options (Table 1 defaults) to a subcommand."""
    from biped_common.model.params import DEFAULT_BODY_INERTIA_KGM2, DEFAULT_FOOT_MASS_KG

    group = parser.add_argument_group('model (Table 1; I and m are not in the paper)')
    group.add_argument('--body-mass', type=ranged('--body-mass'), default=TABLE1['body_mass'],
                       metavar='KG', help=hint('M, body mass', '--body-mass'))
    group.add_argument('--com-distance', type=ranged('--com-distance'),
                       default=TABLE1['com_distance'], metavar='M',
                       help=hint('L, ankle to body CoM', '--com-distance'))
    group.add_argument('--half-foot-length', type=ranged('--half-foot-length'),
                       default=TABLE1['half_foot_length'], metavar='M',
                       help=hint('l, ankle to heel/toe edge, < L (the foot is shorter than '
                               'the robot)', '--half-foot-length'))
    group.add_argument('--inertia', type=ranged('--inertia'),
                       default=DEFAULT_BODY_INERTIA_KGM2, metavar='KGM2',
                       help=hint(f'I, body inertia about the ankle, in [M L^2, '
                               f'{INERTIA_FACTOR_MAX:g} M L^2]', '--inertia'))
    group.add_argument('--foot-mass', type=ranged('--foot-mass'), default=DEFAULT_FOOT_MASS_KG,
                       metavar='KG', help=hint('m, foot mass, <= M', '--foot-mass'))


def add_preset_model_options(parser: argparse.ArgumentParser) -> None:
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
        group.add_argument(flag, dest=dest, type=ranged(flag), default=None, metavar=metavar,
                           help=f"{text}; range {RANGES[flag].text()} (default: the "
                           "--model's)")
    group.add_argument('--damping', type=ranged('--damping'), default=None, metavar='NMS',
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


def resolve_model(args: argparse.Namespace) -> None:
    """Fill the model options the user did not give from the --model preset."""
    base = preset_params(args.model)
    for dest, field_name in MODEL_FIELDS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, getattr(base, field_name))
    if args.damping is None:
        args.damping = preset_damping(args.model)


def add_law_options(parser: argparse.ArgumentParser, laws: Sequence[str], default: str) -> None:
    """Add the law options (kind, gains, reference, slope estimate) to a subcommand."""
    group = parser.add_argument_group('law and load')
    group.add_argument('--law', choices=laws, default=default,
                       help='no-gc: law (1); gc: law (2)/(22); gc-cop: law (20) with K_f in '
                       'CoP units (default %(default)s)')
    group.add_argument('--Kd', type=ranged('--Kd'), default=TABLE1['Kd'],
                       help=hint('K_d', '--Kd'))
    group.add_argument('--Kp', type=ranged('--Kp'), default=TABLE1['Kp'],
                       help=hint('K_p', '--Kp'))
    group.add_argument('--Kf', type=ranged('--Kf'), default=TABLE1['Kf'],
                       help=hint('K_f, N m/(N s), or N m/(m s) for gc-cop', '--Kf'))
    group.add_argument('--theta-d', type=ranged('--theta-d'), default=TABLE1['theta_d'],
                       metavar='RAD', help=hint('theta_d (within the fall angle)', '--theta-d'))
    group.add_argument('--dalpha', type=ranged('--dalpha'), default=0.0, metavar='RAD',
                       help=hint('compensation error of law (22)', '--dalpha'))
    group.add_argument('--alpha', type=ranged('--alpha'), default=TABLE1['alpha'],
                       metavar='RAD', help=hint('slope angle of eq. (21)', '--alpha'))


def check_model(args: argparse.Namespace) -> None:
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


def model_params(args: argparse.Namespace, bilateral: bool = False) -> Any:
    """The PlaneParams the model options describe."""
    from biped_common.model.params import PlaneParams

    return PlaneParams(
        body_mass_kg=args.body_mass,
        com_distance_m=args.com_distance,
        body_inertia_kgm2=args.inertia,
        foot_mass_kg=args.foot_mass,
        foot_half_length_m=args.half_foot_length,
        bilateral_contact=bilateral,
    )


def law_of(args: argparse.Namespace, kind: str, use_dalpha: bool = True) -> Any:
    """The BalanceLaw of the given kind with the law options as its gains."""
    from balance_controller.control_law.laws import BalanceLaw

    return BalanceLaw(kind=kind, kd=args.Kd, kp=args.Kp, kf=args.Kf,
                      theta_d_rad=args.theta_d, dalpha_rad=args.dalpha if use_dalpha else 0.0)
