"""The identified gravity compensation on the pilot slope against the true and nominal models.

Runs the pilot-slope scenario in lockstep (`biped_balance.loop.build_cycle`) with the mock's
body mass or CoM height perturbed, the supervisor holding the nominal model, the mock's true
model (`true-excited`: and the identification's excitation in HOLD, the identified runs'
hold with the true model after it), or the model identified in HOLD (`gravity_model:
identified`), and prints per run:
the peak |CoP x| after the slope flattens (10 s), the time until |CoP x| stays within 2 mm,
the integral of |CoP x| after the flattening (a measure without the settling time's steps),
the smallest CoP margin to the support edge during the hold, the G used, and a FAULT if any;
then a table: per mock and model the mean peak, the settling's mean +- standard deviation
(range), the identified G's error, and the identified - true settling paired by seed.

Usage (from the worktree; a few minutes per run on a loaded machine)::

    python bench/ident_slope.py --mock height1.2 --model identified --seeds 0 1 2
    python bench/ident_slope.py --flat --mock nominal mass1.2   # the estimates, flat ground
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from balance_controller.supervisor import PLANES
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.loop import build_cycle, lockstep_spec
from biped_balance.loop.spec import mock_plane_params

#: The band the settling time is measured to, m.
SETTLE_BAND_M = 0.002
#: The lockstep cycle's period, s.
PERIOD_S = 0.001
#: When the pilot slope starts to flatten, s.
FLATTEN_S = 10.0
MOCKS = {'mass1.2': (1.2, 1.0), 'mass0.8': (0.8, 1.0), 'height1.2': (1.0, 1.2),
         'height0.8': (1.0, 0.8), 'nominal': (1.0, 1.0)}


def robot_of(mass_f: float, height_f: float) -> dict[str, float]:
    """The mock's perturbed `robot` section (as the identification test perturbs it)."""
    robot = {'body_mass_kg': 3.62 * mass_f, 'com_height_m': 0.15 * height_f}
    if height_f > 1.0:  # keep the body inertia above M L^2
        robot |= {'body_inertia_sagittal_kgm2': 0.097 * height_f ** 2,
                  'body_inertia_frontal_kgm2': 0.119 * height_f ** 2}
    return robot


def run(mock: str, model: str, seed: int, excitation_rad: float,
        duration_s: float = 20.0) -> dict[str, object]:
    """One pilot-slope run; its figures."""
    mass_f, height_f = MOCKS[mock]
    base = builtin_scenario('pilot-slope').runs[0]
    r = dataclasses.replace(base, mock={'robot': robot_of(mass_f, height_f)}, seed=seed,
                            duration_s=duration_s)
    # the supervisor's model: the nominal robot's, or (true) the perturbed mock's
    spec = lockstep_spec(base)
    sup = dataclasses.replace(spec.supervisor, unstable_gains='warn')
    if model in ('true', 'true-excited'):
        true = mock_plane_params(r)
        sup = dataclasses.replace(sup, sagittal_params=true['sagittal'],
                                  frontal_params=true['frontal'])
    if model == 'identified':
        sup = dataclasses.replace(sup, gravity_model='identified',
                                  hold_excitation_rad=excitation_rad)
    if model == 'true-excited':  # the true model after the identification's hold
        sup = dataclasses.replace(sup, hold_excitation_rad=excitation_rad)
    spec = dataclasses.replace(spec, run=r, supervisor=sup)
    cycle, rig = build_cycle(spec)
    n = round(duration_s / PERIOD_S)
    t = np.full(n, np.nan)
    cop = np.full(n, np.nan)
    hold_margin = math.inf
    cycle.open(0.0)
    try:
        for k in range(n):
            rec = cycle.step(k * PERIOD_S)
            t[k] = rec.now_s
            if rec.est.valid:
                cop[k] = rec.est.cop_x_in_base_m
                if cycle.supervisor.state.name == 'HOLD':
                    hold_margin = min(hold_margin, rec.est.margin_m)
    finally:
        cycle.close()
    s = cycle.supervisor
    fault = next((f'{st.name} at {tt:.3f} s: {why}' for tt, st, why in s.transitions
                  if st.name in ('FAULT', 'ESTOP')), '')
    after = (t >= FLATTEN_S) & np.isfinite(cop)
    peak = float(np.max(np.abs(cop[after]))) if after.any() else math.nan
    outside = np.flatnonzero(after & (np.abs(cop) > SETTLE_BAND_M))
    settle = float(t[outside[-1]] - FLATTEN_S) if outside.size else 0.0
    # the integral of |CoP x| after the flattening: a measure without the settling's steps
    iae = float(np.sum(np.abs(cop[after])) * PERIOD_S)
    g_used = {p: s._ctrl[p].law.gravity_moment_nm for p in PLANES}
    truth = {p: rig.mock.physics.plane_params[p].gravity_moment_nm for p in PLANES}
    return {'mock': mock, 'model': model, 'seed': seed, 'fault': fault,
            'peak_mm': peak * 1e3, 'settle_s': math.nan if fault else settle,
            'cop_iae_mm_s': math.nan if fault else iae * 1e3,
            'hold_margin_mm': hold_margin * 1e3, 'g_used': g_used, 'g_true': truth,
            'ident': {p: (e.gravity_moment_nm, e.gravity_moment_ci_nm, e.reason,
                          e.gravity_lean_rad)
                      for p, e in s.identification.items()}}


def flat(mock: str, excitation_rad: float, seed: int = 0) -> dict[str, object]:
    """The estimates of the hold on flat ground (the push scenario's, before its push)."""
    mass_f, height_f = MOCKS[mock]
    base = builtin_scenario('push').runs[0]
    r = dataclasses.replace(base, mock={'robot': robot_of(mass_f, height_f)}, seed=seed,
                            duration_s=3.0)
    spec = lockstep_spec(base)
    sup = dataclasses.replace(spec.supervisor, unstable_gains='warn',
                              hold_excitation_rad=excitation_rad)
    cycle, rig = build_cycle(dataclasses.replace(spec, run=r, supervisor=sup))
    cycle.open(0.0)
    try:
        for k in range(2100):
            cycle.step(k * PERIOD_S)
    finally:
        cycle.close()
    out: dict[str, object] = {'mock': mock, 'seed': seed}
    for p, e in cycle.supervisor.identification.items():
        g = rig.mock.physics.plane_params[p].gravity_moment_nm
        out[p] = (f'true {g:.3f}, estimate {e.gravity_moment_nm:.3f} +/- '
                  f'{e.gravity_moment_ci_nm:.3f} ({e.gravity_moment_nm / g - 1:+.2%}), '
                  f'lean {e.gravity_lean_rad:+.4f} rad, torque delay '
                  f'{e.torque_delay_s * 1e3:.2f} +/- {e.torque_delay_ci_s * 1e3:.2f} ms, '
                  f'{e.reason or "identified"}')
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--mock', nargs='+', default=['height1.2'], choices=sorted(MOCKS))
    ap.add_argument('--model', nargs='+', default=['identified'],
                    choices=['true', 'true-excited', 'nominal', 'identified'])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0])
    ap.add_argument('--excitation-rad', type=float, default=0.05)
    ap.add_argument('--duration-s', type=float, default=20.0)
    ap.add_argument('--flat', action='store_true',
                    help='only the estimates of the hold on flat ground')
    a = ap.parse_args()
    if a.flat:
        for mock in a.mock:
            for seed in a.seeds:
                print(flat(mock, a.excitation_rad, seed), flush=True)
        return
    results = []
    for mock in a.mock:
        for model in a.model:
            for seed in a.seeds:
                o = run(mock, model, seed, a.excitation_rad, a.duration_s)
                print(o, flush=True)
                results.append(o)
    for line in summary(results):
        print(line)


def summary(results: list[dict[str, object]]) -> list[str]:
    """The table of the runs: per mock and model, and identified - true paired by seed.

    Per mock and model: the mean peak |CoP x| after the flattening; the settling time's
    mean +- sample standard deviation (range); the identified runs' G error against the mock's
    truth per plane (range over the seeds). Then identified - true (and - true-excited)
    settling, paired by seed.
    """
    out = []
    by = {(o['mock'], o['model'], o['seed']): o for o in results}
    mocks = list(dict.fromkeys(o['mock'] for o in results))
    models = list(dict.fromkeys(o['model'] for o in results))
    for mock in mocks:
        for model in models:
            runs = [o for o in results if o['mock'] == mock and o['model'] == model]
            if not runs:
                continue
            settle = np.array([o['settle_s'] for o in runs], dtype=float)
            peak = np.mean([o['peak_mm'] for o in runs])
            faults = sum(bool(o['fault']) for o in runs)
            sd = float(np.std(settle, ddof=1)) if settle.size > 1 else 0.0
            line = (f'{mock:9s} {model:10s} {peak:.2f} mm, {np.mean(settle):.3f} +/- '
                    f'{sd:.3f} s ({np.min(settle):.2f}-{np.max(settle):.2f})')
            if model == 'identified':
                for plane in ('sagittal', 'frontal'):
                    errs = [o['ident'][plane][0] / o['g_true'][plane] - 1.0
                            for o in runs if o['ident']]
                    if errs:
                        line += f', {plane} G {min(errs):+.2%} to {max(errs):+.2%}'
            out.append(line + (f', {faults} FAULT' if faults else ''))
        if 'identified' in models:
            for ref in ('true', 'true-excited'):
                seeds = [o['seed'] for o in results if o['mock'] == mock and o['model'] == ref]
                pairs = [(by[(mock, 'identified', k)], by[(mock, ref, k)]) for k in seeds
                         if (mock, 'identified', k) in by]
                d, iae = (np.array([o[key] - r[key] for o, r in pairs], dtype=float)
                          for key in ('settle_s', 'cop_iae_mm_s'))
                if iae.size:
                    ref_iae = np.mean([r['cop_iae_mm_s'] for _, r in pairs])
                    out.append(f'{mock:9s} identified - {ref}, integral of |CoP x| after '
                               f'the flattening, paired by seed: {np.mean(iae):+.4f} mm s '
                               f'({np.min(iae):+.4f} to {np.max(iae):+.4f}; {ref} '
                               f'{ref_iae:.3f} mm s; larger in {int(np.sum(iae > 0))} of '
                               f'{iae.size})')
                if d.size:
                    se = float(np.std(d, ddof=1)) / math.sqrt(d.size) if d.size > 1 else 0.0
                    out.append(f'{mock:9s} identified - {ref}, paired by seed: '
                               f'{np.mean(d):+.4f} s (standard error {se:.4f} s; '
                               f'{np.min(d):+.3f} to {np.max(d):+.3f}; '
                               f'slower in {int(np.sum(d > 1e-9))}, faster in '
                               f'{int(np.sum(d < -1e-9))}, equal in '
                               f'{int(np.sum(np.abs(d) <= 1e-9))} of {d.size})')
    return out


if __name__ == '__main__':
    main()
