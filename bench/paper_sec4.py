"""The paper's robot experiments (Sec. 4) on the mock with sensitivity runs, as tables.

The tables of docs/paper-claims.md ("Sec. 4"). Every row is a lockstep run made here (no
bags, the stage timing off): the mock robot over the real CAN path, bridge, CoP estimator
and supervisor, in simulated time. Prints Markdown tables: per claim the paper's figure,
the measured one, the verdict (holds / holds in shape / not reproduced), and per mock
parameter the verdict depends on (ankle friction, body inertia, foot mass) the same runs
with that parameter changed; then the linear analysis of Sec. 5 at the Sec. 4.3 gains on
the mock's plane.

    .venv/bin/python bench/paper_sec4.py            # about 3-5 min on 2 busy cores
    .venv/bin/python bench/paper_sec4.py --jobs 1   # one process

Deterministic: the same code gives the same table (re-run it after a change of the loop's
timing: the verdicts are computed, not written in).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from balance_controller.analysis import Load, analyze_law
from balance_controller.control_law import BalanceLaw
from balance_controller.supervisor import DEFAULT_PLANT_DAMPING_NMS_PER_RAD
from biped_balance.lockstep.analysis import align_input, cop_oscillation_m, fell, fig14_band
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import (
    FIG14_FLATTENINGS,
    FLATTEN_SPEED_S,
    SEC43_GAINS,
    PlaneGains,
    RunSpec,
    builtin_scenario,
)
from biped_balance.loop.spec import mock_plane_params

#: CoP band of the settling time, m (the report's default).
SETTLE_BAND_M = 0.005
#: The paper's Sec. 4.2 displacement of the ankle after the flattening, rad.
PAPER_PILOT_DISPLACEMENT_RAD = 0.161
#: The paper's Fig. 13 CoP amplitude without the compensation, m.
PAPER_FIG13_AMPLITUDE_M = 0.06
#: The mock's default ankle-pitch friction per joint: viscous N·m·s/rad, Coulomb N·m.
MOCK_VISCOUS = 0.15
MOCK_COULOMB = 0.03
#: The mock's default sagittal body inertia about the ankle, kg m² (its minimum: M L²).
MOCK_INERTIA = 0.097
MIN_INERTIA = 3.62 * 0.15 ** 2
#: The mock's default foot mass (both feet), kg.
MOCK_FOOT_KG = 0.5


def _pitch_friction(viscous: float, coulomb: float = MOCK_COULOMB) -> dict[str, Any]:
    joint = {'viscous_nms_per_rad': viscous, 'coulomb_nm': coulomb}
    return {'joints': {'left_ankle_pitch': dict(joint), 'right_ankle_pitch': dict(joint)}}


def _inertia(value: float) -> dict[str, Any]:
    return {'robot': {'body_inertia_sagittal_kgm2': value}}


def _foot(value: float) -> dict[str, Any]:
    return {'robot': {'foot_mass_kg': value}}


#: Sensitivity: (label, mock overrides) per parameter.
SENSITIVITY: dict[str, list[tuple[str, dict[str, Any]]]] = {
    'ankle friction': [
        ('viscous 0.0', _pitch_friction(0.0)), ('viscous 0.02', _pitch_friction(0.02)),
        ('Coulomb 0', _pitch_friction(MOCK_VISCOUS, 0.0)),
        ('viscous 0.0, Coulomb 0', _pitch_friction(0.0, 0.0)),
        ('viscous 0.053, Coulomb 0', _pitch_friction(0.053, 0.0))],
    'body inertia': [(f'I {v:g} kg m2', _inertia(v)) for v in (0.082, 0.12)],
    'foot mass': [(f'm {v:g} kg', _foot(v)) for v in (0.12, 1.0)],
}


@dataclass
class Outcome:
    """What a row needs from one run (picklable: computed in the worker)."""

    name: str
    fell: bool
    fall_s: float | None
    disturbance_s: float | None
    peak_after_m: float | None
    max_after_switch_m: float | None
    settle_s: float | None
    rms_m: float
    displacement_rad: float | None
    align: Any = None
    refused: str | None = None


def _window_mean(t: np.ndarray, v: np.ndarray, lo: float, hi: float) -> float | None:
    sel = (t >= lo) & (t < hi) & np.isfinite(v)
    return float(v[sel].mean()) if sel.any() else None


def _critical(reason: str) -> str:
    """The supervisor's refusal, short: its critical K_f."""
    key = 'critical K_f = '
    if key in reason:
        return f'unstable: critical K_f {reason.split(key, 1)[1].split()[0]}'
    return reason


def _measure(spec: RunSpec) -> Outcome:
    try:
        runner = LockstepRunner(spec, stage_timing=False)
    except ValueError as exc:      # the supervisor refuses gains unstable on this plant
        return Outcome(spec.name, False, None, None, None, None, None, math.nan, None,
                       refused=_critical(str(exc)))
    result = runner.run()
    t = result.column('t_s')
    cop = result.column('cop_x_m')
    pitch = 0.5 * (result.column('q_left_ankle_pitch') + result.column('q_right_ankle_pitch'))
    down = fell(result)
    lost = t[result.column('contact_flat') < 0.5]
    faults = [tt for tt, s, _ in result.transitions if s in ('fault', 'estop')]
    fall_s = min([*lost[:1].tolist(), *faults]) if down and (lost.size or faults) else None
    dist = spec.disturbance_time_s()
    peak = settle = disp = None
    if dist is not None:
        after = (t >= dist) & np.isfinite(cop)
        if after.any():
            k = np.argmax(np.abs(cop[after]))
            peak = float(cop[after][k])
        if not down:
            outside = np.flatnonzero(after & (np.abs(cop) > SETTLE_BAND_M))
            settle = float(t[outside[-1]] - dist) if outside.size else 0.0
            end = t[-1]
            final = _window_mean(t, pitch, end - 0.5, end + 1.0)
            before = _window_mean(t, pitch, dist - 0.5, dist)
            disp = None if final is None or before is None else final - before
    return Outcome(spec.name, down, fall_s, dist, peak, result.summary['max_abs_cop_x'],
                   settle, cop_oscillation_m(result), disp,
                   align_input(result) if spec.name.startswith('fig14') and not down
                   else None)


def _mm(x: float | None) -> str:
    return 'n/a' if x is None else f'{x * 1e3:.1f} mm'


def _s(x: float | None) -> str:
    return 'n/a' if x is None else f'{x:.2f} s'


def _outcome(o: Outcome) -> str:
    if o.refused:
        return f'refused by the supervisor ({o.refused})'
    if o.fell:
        return f'falls at {_s(o.fall_s)}'
    return f'keeps balance, peak CoP {_mm(o.peak_after_m)}, settled {_s(o.settle_s)} after'


# -- the runs --------------------------------------------------------------------------------

def _pilot(mock: dict[str, Any] | None = None, tag: str = '', duration_s: float = 20.0
           ) -> RunSpec:
    run = builtin_scenario('pilot-slope').runs[0]
    return replace(run, name=f'pilot{tag}', mock=mock or {}, duration_s=duration_s)


def _sec43(deg: float, law: str, mock: dict[str, Any] | None = None, tag: str = '',
           duration_s: float = 20.0) -> RunSpec:
    runs = {r.name: r for r in builtin_scenario('gc-vs-nogc').runs}
    run = runs[f'sec43-{deg:g}deg-{"gc" if law == "gc" else "nogc"}']
    return replace(run, name=f'{run.name}{tag}', mock=mock or {}, duration_s=duration_s)


def _fig14(law: str = 'no-gc', mock: dict[str, Any] | None = None, tag: str = '',
           duration_s: float = 16.0) -> list[RunSpec]:
    runs = builtin_scenario('reproducibility').runs
    kd, kp, kf = SEC43_GAINS
    return [replace(r, name=f'{r.name}{tag}', duration_s=duration_s, mock=mock or {},
                    sagittal=PlaneGains(law, kd, kp, kf)) for r in runs]


def _speeds() -> list[RunSpec]:
    return [replace(r, duration_s=14.0) for r in builtin_scenario('flatten-speed').runs]


def plan() -> dict[str, RunSpec]:
    """Every run of the tables, by key."""
    specs: dict[str, RunSpec] = {'pilot': _pilot()}
    for deg in (6.3, 5.0):
        for law in ('gc', 'no-gc'):
            specs[f'sec43-{deg:g}-{law}'] = _sec43(deg, law)
    for spec in _fig14():
        specs[spec.name] = spec
    for spec in _fig14('gc', tag='-law2', duration_s=14.0):
        specs[spec.name] = spec
    for spec in _speeds():
        specs[spec.name] = spec
    for param, cases in SENSITIVITY.items():
        for k, (_, mock) in enumerate(cases):
            tag = f'-{param.split()[-1]}{k}'
            specs[f'pilot{tag}'] = _pilot(mock, tag, 14.0 if param == 'ankle friction'
                                          else 16.0)
            for law in ('gc', 'no-gc'):
                specs[f'sec43-6.3-{law}{tag}'] = _sec43(6.3, law, mock, tag, 16.0)
            if param == 'ankle friction' and k == 1:        # Fig. 14 with less friction
                for spec in _fig14(mock=mock, tag=tag, duration_s=14.0):
                    specs[spec.name] = spec
    return specs


# -- the tables ------------------------------------------------------------------------------

def _verdict(holds: bool, shape: bool = False) -> str:
    return 'holds' if holds else 'holds in shape' if shape else 'not reproduced'


def _fig14_stats(out: dict[str, Outcome], names: list[str]) -> dict[str, Any]:
    alive = [out[n] for n in names if not out[n].fell]
    return fig14_band([o.align for o in alive], [o.disturbance_s for o in alive],
                      [n for n in names if out[n].fell])


def tables(out: dict[str, Outcome]) -> list[str]:
    """The Markdown lines."""
    lines = ['| claim (paper) | paper | measured | verdict |', '|---|---|---|---|']

    def row(claim: str, paper: str, measured: str, verdict: str) -> None:
        lines.append(f'| {claim} | {paper} | {measured} | {verdict} |')

    p = out['pilot']
    ok = (not p.fell and p.settle_s is not None and p.settle_s <= 5.0
          and p.displacement_rad is not None
          and abs(abs(p.displacement_rad) - PAPER_PILOT_DISPLACEMENT_RAD) < 0.016)
    row('4.2 pilot, Fig. 11: law (20), Kd 0.001, Kp 20, Kf 90, 6.3 deg flattened at 10 s: '
        'the CoP goes forward and back to 0, settled by ~15 s; ankle displacement',
        '0.161 rad (0.156 expected)',
        f'{_outcome(p)}; displacement {p.displacement_rad:+.4f} rad' if not p.fell
        else _outcome(p), _verdict(ok, not p.fell))
    gc63, nogc63 = out['sec43-6.3-gc'], out['sec43-6.3-no-gc']
    row('4.3, Kd 0.2, Kp 28.2, Kf 0.18, 6.3 deg, law (1): "the robot fell over"', 'falls',
        _outcome(nogc63), _verdict(nogc63.fell))
    row('4.3, same, 6.3 deg, law (2)', '(not reported)', _outcome(gc63), '-')
    gc5, nogc5 = out['sec43-5-gc'], out['sec43-5-no-gc']
    row('4.3, Fig. 12: 5 deg, law (2): like Fig. 11', 'CoP back to 0', _outcome(gc5),
        _verdict(not gc5.fell and gc5.settle_s is not None and gc5.settle_s <= 5.0))
    amp = max(abs(nogc5.max_after_switch_m or 0.0), 0.0)
    row('4.3, Fig. 13: 5 deg, law (1): "both responses tended to oscillate", CoP amplitude',
        '~0.06 m', f'{_outcome(nogc5)}; largest \\|CoP x\\| from the switch {_mm(amp)}',
        _verdict(not nogc5.fell and amp > 0.05, not nogc5.fell and amp > 0.03))
    for deg, gc, nogc in ((6.3, gc63, nogc63), (5, gc5, nogc5)):
        ratio = nogc.rms_m / gc.rms_m if gc.rms_m > 0 else math.nan
        row(f'4.3, {deg:g} deg: the removal of the compensation "facilitates the '
            'oscillations" (CoP RMS from the switch, law (1) / law (2))', '> 1 (Figs. 12-13)',
            f'{_mm(nogc.rms_m)} / {_mm(gc.rms_m)} = {ratio:.2f}',
            _verdict(ratio > 1.5, ratio > 1.1))
    fig = [n for n in out if n.startswith('fig14-') and n.count('-') == 1]
    st = _fig14_stats(out, fig)
    survived = [n for n in fig if not out[n].fell]
    peaks = ', '.join(_mm(out[n].peak_after_m) for n in survived)
    ok = (len(survived) == 5 and len(st['aligned']) == 5 and st['mean_final_cop_x_m'] is not None
          and abs(st['mean_final_cop_x_m']) < SETTLE_BAND_M)
    flat = ', '.join(f'{dt:g} s at {at:g} s' for at, dt in FIG14_FLATTENINGS)
    row(f'4.4, Fig. 14: 9 deg, law (1) (its caption), five fast flattenings ({flat}) the '
        'robot survives, each \\|CoP\\| past 0.05 m, realigned, CoP converges to 0',
        'five survive, converge',
        f'{len(survived)} of 5 survive; peaks {peaks}; {len(st["aligned"])} aligned; mean '
        f'final CoP {_mm(st["mean_final_cop_x_m"])}', _verdict(ok, len(survived) >= 2))
    band = st['band_max_abs_cop_x_m']
    row('4.4, Fig. 14(d): "the 95 % confident trajectory had exceeded the limit +-0.06 m"',
        'exceeds 0.06 m', f'band max {_mm(band)}, past 0.06 m for '
        f'{_s(st["band_beyond_paper_limit_s"])}; mean peak {_mm(st["mean_peak_cop_x_m"])}',
        _verdict(band is not None and band > 0.06 and (st['band_beyond_paper_limit_s'] or 0)
                 > 0.05, band is not None and band > 0.06))
    speeds = [f'flatten-{dt:g}s' for dt in FLATTEN_SPEED_S]
    text = '; '.join(f'{dt:g} s: {"falls" if out[n].fell else "survives"}'
                     for dt, n in zip(FLATTEN_SPEED_S, speeds, strict=True))
    row('4.4: "depending on the slope-flattening speed, the robot sometimes fell over: it '
        'never did at an intentional slow change" (9 deg, law (1))', 'fast falls, slow never',
        text, _verdict(out[speeds[0]].fell and not out[speeds[-1]].fell))

    lines += ['', '| parameter (mock default) | value | pilot (4.2) | 4.3, 6.3 deg, law (2) '
              '| 4.3, 6.3 deg, law (1) | Fig. 14 (law (1)) |', '|---|---|---|---|---|---|']
    defaults = {'ankle friction': f'viscous {MOCK_VISCOUS:g} N m s/rad, Coulomb '
                                  f'{MOCK_COULOMB:g} N m per ankle',
                'body inertia': f'I {MOCK_INERTIA:g} kg m2 (min M L^2 = {MIN_INERTIA:.4f})',
                'foot mass': f'm {MOCK_FOOT_KG:g} kg'}
    lines.append(f'| (defaults) | as the rows above | {_outcome(p)} | {_outcome(gc63)} | '
                 f'{_outcome(nogc63)} | {len(survived)} of 5 survive |')
    fig2 = [n for n in out if n.endswith('-law2')]
    st2 = _fig14_stats(out, fig2)
    lines.append(f'| law of Fig. 14 | law (2) (the text: "the conditions of Sec. 4.3") | | | | '
                 f'{len(fig2) - len(st2["fell"])} of 5 survive, band max '
                 f'{_mm(st2["band_max_abs_cop_x_m"])} |')
    for param, cases in SENSITIVITY.items():
        for k, (label, _) in enumerate(cases):
            tag = f'-{param.split()[-1]}{k}'
            fig_tag = [n for n in out if n.startswith('fig14-') and n.endswith(tag)]
            fig_text = ''
            if fig_tag:
                alive = sum(not out[n].fell for n in fig_tag)
                fig_text = f'{alive} of 5 survive'
            lines.append(f'| {param} ({defaults[param]}) | {label} | {_outcome(out["pilot" + tag])}'
                         f' | {_outcome(out["sec43-6.3-gc" + tag])} | '
                         f'{_outcome(out["sec43-6.3-no-gc" + tag])} | {fig_text} |')
    return lines


def analysis_lines() -> list[str]:
    """Sec. 5's gain margin at the Sec. 4.3 gains on the mock's sagittal plane."""
    params = mock_plane_params(_pilot())['sagittal']
    flat = replace(params, ankle_height_m=0.0)
    kd, kp, kf = SEC43_GAINS
    lines = ['', 'Sec. 5 on the mock\'s sagittal plane (I '
             f'{flat.body_inertia_kgm2:.4f} kg m2 with the rotors, l {flat.foot_half_length_m:g}'
             f' m), Kd {kd:g} + drives, Kp {kp:g}, Kf {kf:g}, 5 deg:', '',
             '| drives\' damping N m s/rad | law | critical Kf | gain margin | poles rad/s |',
             '|---|---|---|---|---|']
    for damping in (0.0, DEFAULT_PLANT_DAMPING_NMS_PER_RAD):
        for law in ('no-gc', 'gc'):
            r = analyze_law(flat, BalanceLaw(kind=law, kd=kd + damping, kp=kp, kf=kf),
                            Load(ground_tilt_rad=math.radians(5.0)))
            poles = ', '.join(f'{re:.3g}{im:+.3g}j' if im else f'{re:.3g}'
                              for re, im in r.eigenvalues if im >= 0)
            lines.append(f'| {damping:g} | {"(1)" if law == "no-gc" else "(2)"} | '
                         f'{r.kf_critical:.4g} | {r.gain_margin:.4g} | {poles} |')
    return lines


def chosen_parameter_lines() -> list[str]:
    """The model's chosen parameters behind two Sec. 3 "holds" (Fig. 4's K_f = 0.3, Fig. 9)."""
    from scipy.optimize import brentq

    from balance_controller.analysis import pole_placement_gains
    from balance_controller.simulation import simulate
    from biped_common.model import PlaneParams

    lines = ['', 'Chosen parameters behind Sec. 3 verdicts (the model, Table 1, alpha 0.1):', '',
             '| claim | parameter | value | result |', '|---|---|---|---|']
    load = Load(ground_tilt_rad=0.1)

    def crit(inertia: float) -> float:
        return analyze_law(PlaneParams(body_inertia_kgm2=inertia), BalanceLaw(), load
                           ).kf_critical

    i_star = brentq(lambda i: crit(i) - 0.3, 0.091, 0.3)
    lines.append(f'| Fig. 4: K_f = 0.3 unstable | I (kg m2; default 0.15) | threshold '
                 f'{i_star:.4f} | critical K_f = 0.3 there (law (2)) |')
    for inertia in (round(i_star - 0.006, 3), round(i_star + 0.006, 3), 0.15):
        params = PlaneParams(body_inertia_kgm2=inertia, bilateral_contact=True)
        run = simulate(params, BalanceLaw(kf=0.3), slope=0.1, duration_s=15.0,
                       record_every=None)
        tail = run.summary['final_theta']
        verdict = ('falls' if run.fell else 'converges to -alpha' if abs(tail + 0.1) < 1e-3
                   else 'does not converge')
        lines.append(f'| | | {inertia:g} | critical K_f {crit(inertia):.3f}; bilateral run: '
                     f'{verdict} (theta {tail:+.3f} rad at 15 s) |')
    base = PlaneParams()
    for pole in (10.0, 13.0, 16.0):
        g = pole_placement_gains(base, load, (-pole, -pole, -pole))
        run = simulate(base, BalanceLaw(kd=g.kd, kp=g.kp, kf=g.kf), slope=0.1, duration_s=5.0,
                       record_every=None)
        lines.append(f'| Fig. 9: "about 0.6 s" | triple root of (25), rad/s | -{pole:g} | '
                     f'Kd {g.kd:.2f}, Kp {g.kp:.2f}, Kf {g.kf:.3f}: 2 % settling '
                     f'{_s(run.summary["settling_time"])} |')
    return lines


def main(argv: list[str] | None = None) -> int:
    """Run every row and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--jobs', type=int, default=min(2, os.cpu_count() or 1),
                        help='worker processes (default 2)')
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error('--jobs must be >= 1')
    specs = plan()
    t0 = time.perf_counter()
    if args.jobs == 1:
        measured = [_measure(s) for s in specs.values()]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            measured = list(pool.map(_measure, specs.values(), chunksize=1))
    out: dict[str, Outcome] = {}
    for key, o in zip(specs, measured, strict=True):
        out[key] = out[o.name] = o
    print('\n'.join(tables(out) + analysis_lines() + chosen_parameter_lines()))
    sim = sum(s.duration_s for s in specs.values())
    print(f'\n{len(specs)} runs, {sim:g} simulated s, {time.perf_counter() - t0:.0f} s wall '
          f'({args.jobs} jobs)', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
