"""The `tune` subcommand: argparse definitions, printing and the run function."""

from __future__ import annotations

import argparse
from typing import Any

from biped_balance.cli_support import (
    CliError,
    Command,
    Range,
    check_output_file,
    float_list,
    json_dumps,
    ranged_float,
)

_WEIGHT = Range(0.0, 1e8)
_INPUT = Range(1e-6, 1e8)
_SETTLE = Range(0.01, 60.0, 's')
_ZETA = Range(0.0, 1.0, lo_open=True)
_FACTOR = Range(1.0, 100.0)
_DAMPING = Range(0.0, 100.0, 'N m s/rad')


def add_tune_arguments(tune: argparse.ArgumentParser) -> None:
    """Options of `tune`."""
    tune.add_argument('--method', choices=('lqr', 'poles'), default='lqr',
                      help="lqr: the paper's LQR design (Sec. 4.3; weights below); poles: "
                      'pole placement for a settling time (default %(default)s)')
    tune.add_argument('--law', choices=('gc-cop', 'gc'), default='gc-cop',
                      help='the law written: gc-cop (law (20), K_f in N m/(m s), what the '
                      'shipped parameters run) or gc (law (2), K_f in N m/(N s)) '
                      '(default %(default)s)')
    tune.add_argument('--model-file', metavar='YAML',
                      help='the robot model: a balance parameters file (config/balance.yaml '
                      'layout) or {sagittal: {body_mass_kg: ...}, frontal: {...}}; fields '
                      "not given keep the shipped robot's (default: the shipped robot)")
    tune.add_argument('--damping', type=ranged_float(_DAMPING), default=None, metavar='NMS',
                      help="the drives' viscous damping per plane, in the plant: subtracted "
                      "from the designed K_d, added back by the supervisor's check; range "
                      f"{_DAMPING.text()} (default: the supervisor's 0.3)")
    lqr = tune.add_argument_group('lqr')
    lqr.add_argument('--state-weights', type=float_list(3, _WEIGHT),
                     default=(1000.0, 1.0, 1.0), metavar='P1,P2,P3',
                     help='diag of P on (theta, dtheta, tau_f), P1 > 0; each in range '
                     f'{_WEIGHT.text()} (default 1000,1,1: the paper\'s)')
    lqr.add_argument('--input-weight', type=ranged_float(_INPUT), default=30.0, metavar='Q',
                     help=f"Q on the LQR input (the law's feedback part, see lqr); range "
                     f"{_INPUT.text()} (default "
                     "%(default)s: the paper's)")
    poles = tune.add_argument_group('poles')
    poles.add_argument('--settling-time', type=ranged_float(_SETTLE), default=None,
                       metavar='S', help='2 %% settling time of the dominant pair (real part '
                       f'-4/S); range {_SETTLE.text()}; required with --method poles')
    poles.add_argument('--damping-ratio', type=ranged_float(_ZETA), default=0.8, metavar='Z',
                       help=f'damping ratio of the dominant pair; range {_ZETA.text()} '
                       '(default %(default)s)')
    poles.add_argument('--third-pole-factor', type=ranged_float(_FACTOR), default=3.0,
                       metavar='F', help='the third pole at F times the pair\'s real part; '
                       f'range {_FACTOR.text()} (default %(default)s)')
    out = tune.add_argument_group('output')
    out.add_argument('--out', metavar='FILE',
                     help='write the parameters YAML (balance_suite --ros-args --params-file '
                     'FILE; ros2 launch ... params_file:=FILE); an existing file is refused')
    out.add_argument('--simulate', action='store_true',
                     help='run the gains on the lockstep pilot slope (20 s simulated, about '
                     '5-10 s here) and print the settling time and peak CoP')
    out.add_argument('--json', action='store_true', help='print JSON')


def _fmt_design(d: Any) -> list[str]:
    a = d.analysis
    law = d.law
    unit = 'N m/(m s)' if law.kind.cop_form else 'N m/(N s)'
    eig = ', '.join(f'{re:.4g}{im:+.4g}j' for re, im in a['eigenvalues'])
    lines = [
        f'[{d.plane}] {law.kind.value}: Kd {law.kd:.6g} N m s/rad, Kp {law.kp:.6g} N m/rad, '
        f'Kf {law.kf:.6g} {unit}',
        f"  design ({d.design['method']}): Kd {d.design['kd_total']:.6g} in all (drives "
        f"{d.design['damping_nms_per_rad']:g}), Kp {d.design['kp']:.6g}, Kf "
        f"{d.design['kf_force']:.6g} N m/(N s)",
        f"  Routh-Hurwitz {'stable' if a['routh_stable'] else 'UNSTABLE'}: p3 {a['p3']:.4g}, "
        f"p2 {a['p2']:.4g}, p1 {a['p1']:.4g}, p0 {a['p0']:.4g}; eigenvalues {eig} 1/s",
        f"  gain margin {a['gain_margin']:.4g} decades (critical Kf {a['kf_critical']:.4g} "
        f"N m/(N s), phase crossover {a['omega_0']:.4g} rad/s)",
        f'  sampling: fastest mode |lambda| {d.fastest_mode_radps:.4g} rad/s, |lambda| T '
        f'{d.mode_times_period:.3g} at 1 kHz (limit 0.3)',
        f"  supervisor: {'accepts' if d.supervisor is None else 'refuses: ' + d.supervisor}",
    ]
    return lines


def run_tune(args: argparse.Namespace) -> int:
    """`biped-balance tune`."""
    from balance_controller.supervisor import DEFAULT_PLANT_DAMPING_NMS_PER_RAD, PLANES
    from biped_balance.lab import tune as core

    out = None if args.out is None else check_output_file('--out', args.out,
                                                          suffixes=('.yaml', '.yml'))
    if out is not None and out.exists():
        raise CliError('--out', f'{out} exists (nothing is overwritten): give a new file')
    if args.method == 'poles' and args.settling_time is None:
        raise CliError('--settling-time', 'required with --method poles')
    if args.method == 'lqr' and args.settling_time is not None:
        raise CliError('--settling-time', 'is for --method poles (lqr takes the weights)')
    if args.state_weights[0] <= 0.0:
        raise CliError('--state-weights', 'the first (theta) weight must be > 0')
    damping = DEFAULT_PLANT_DAMPING_NMS_PER_RAD if args.damping is None else args.damping
    try:
        model = (core.shipped_model() if args.model_file is None
                 else core.load_model(args.model_file))
        designs = {p: core.design_plane(
            p, model[p], method=args.method, law_kind=args.law, damping_nms_per_rad=damping,
            state_weights=tuple(args.state_weights), input_weight=args.input_weight,
            settling_time_s=args.settling_time or 1.0, damping_ratio=args.damping_ratio,
            third_pole_factor=args.third_pole_factor) for p in PLANES}
    except core.TuneError as exc:
        raise CliError(exc.option, str(exc)) from None
    params = core.parameters_of({p: d.law for p, d in designs.items()}, model)
    refusal = core.node_refusal(params)
    source = 'the shipped robot' if args.model_file is None else str(args.model_file)
    result: dict[str, Any] = {
        'model': source, 'method': args.method, 'law': args.law, 'damping': damping,
        'planes': {p: {'kd': d.law.kd, 'kp': d.law.kp, 'kf': d.law.kf, 'design': d.design,
                       'analysis': d.analysis, 'fastest_mode_radps': d.fastest_mode_radps,
                       'mode_times_period': d.mode_times_period,
                       'supervisor': d.supervisor} for p, d in designs.items()},
        'nodes_accept': refusal is None, 'nodes_refusal': refusal, 'parameters': params,
        'written': None}
    if not args.json:
        print(f'model: {source}; method {args.method}; law {args.law}; drives\' damping '
              f'{damping:g} N m s/rad per plane')
        for d in designs.values():
            print('\n'.join(_fmt_design(d)))
        print('nodes: ' + ('accept these parameters (declared ranges, start-up '
                           'configuration, ros2 param set)' if refusal is None
                           else f'refuse: {refusal}'))
    if refusal is not None:
        if args.json:
            print(json_dumps(result))
        raise CliError('', f'the nodes would refuse these gains ({refusal}); nothing written')
    if out is not None:
        core.write_parameters(out, core.parameters_yaml(params, core.header_text(designs,
                                                                                 source)))
        result['written'] = str(out)
        if not args.json:
            print(f'wrote {out}')
    if args.simulate:
        sim = core.simulate_pilot({p: d.law for p, d in designs.items()})
        result['simulate'] = sim
        if not args.json:
            def mm(v: float | None) -> str:
                return 'none' if v is None else f'{v * 1e3:+.4g} mm'

            def s(v: float | None) -> str:
                return 'not settled' if v is None else f'{v:.3g} s'

            print(f"pilot slope (lockstep, 20 s): final state {sim['final_state']}"
                  + (f" ({sim['fault']})" if sim['fault'] else ''))
            print(f"  after the slope change at {sim['disturbance_s']:g} s: peak CoP x "
                  f"{mm(sim['peak_cop_x_m'])}, y {mm(sim['peak_cop_y_m'])}; settling into "
                  f"+-{sim['settle_band_m'] * 1e3:g} mm: x {s(sim['settling_time_x_s'])}, "
                  f"y {s(sim['settling_time_y_s'])}")
    if args.json:
        print(json_dumps(result))
    return 0


TUNE_COMMAND = Command(
    'tune', 'gains for the robot model (LQR or pole placement), checked as the nodes check '
    'them, written as a parameters YAML', add_tune_arguments, run_tune)
