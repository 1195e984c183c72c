"""The hold's M g L estimate refitted with the mock's truth: which unmodelled term biased it.

Runs the hold (push: flat ground; pilot-slope: 0.11 rad up-slope) in lockstep with the
mock's body mass or CoM height perturbed and `hold_excitation_rad: 0.05`, keeps the samples
the supervisor fed its identifier and, every cycle, the mock's truth (the plane's true joint
angle, the drives' applied torque, the ground's pitch), then refits each hold:

- ``first``: the first form of the fit (G sin(theta) plus an offset torque c, the rate a
  +-5 sample centred difference, the other columns unaveraged, 20 ms windows), as fed;
- ``first+applied``: with the applied torque (over [t_k-1, t_k]) in place of the commanded;
- ``first+true_angle``: with the applied torque and the true angle;
- ``first+sin(th+a)``: the true angle, the gravity column sin(theta + alpha) with the true
  slope alpha (no offset column);
- ``second``: the second form (sin / cos, columns averaged over +-20 samples, 40 ms
  windows, one Coulomb column, the torque taken as acting at once);
- ``second+true_angle``: it with the true angle;
- ``third``: the third form (+-60 samples with the box kernel, 60 ms windows, two Coulomb
  columns, the torque's delay fitted);
- ``third+true_angle``: it with the true angle;
- ``now``: `HoldIdentifier` as the supervisor runs it (the third form with the triangle
  kernel: the rate from two means, not two samples);
- ``now+true_angle``: it with the true angle.

Prints each hold's G errors against the mock's true M g L, then per scenario and plane the
range of each and how many holds' 95 % half-widths cover the error (docs/calibration.md,
"What biased the first form of the fit"). About 1 s per hold on a quiet core::

    python bench/ident_truth.py --mock nominal mass1.2 --seeds 0 1
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
from ident_slope import MOCKS, robot_of

from balance_controller.identification import HoldIdentifier
from balance_controller.identification.hold import Z95
from balance_controller.supervisor import PLANES
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.loop import build_cycle, lockstep_spec
from biped_common.joints import JOINT_NAMES, PLANE_SIGN
from hardware_bridge.mock.physics import PLANE_JOINTS

#: The first form's Coulomb column, tanh(w / this), rad/s.
FIRST_FORM_SMOOTHING_RADPS = 0.02
#: Cycles run: the 2 s hold and the hand-over.
CYCLES = 2100
VARIANTS = ('first', 'first+applied', 'first+true_angle', 'first+sin(th+a)', 'second',
            'second+true_angle', 'third', 'third+true_angle', 'now', 'now+true_angle')
#: The second form of the fit: sin / cos, averaged columns over a +-20 sample box, 40 ms windows,
#: one Coulomb column of 0.02 rad/s, the torque taken as acting at once.
SECOND_FORM = {'rate_span': 20, 'rate_kernel': 'box', 'window_s': 0.04,
               'fit_torque_delay': False, 'coulomb_smoothing_radps': (0.02,)}
#: The third form: the rate's kernel a box of +-60 samples (the centred difference).
THIRD_FORM = {'rate_kernel': 'box'}


def record(mock: str, scenario: str, seed: int) -> dict[str, dict[str, np.ndarray | float]]:
    """One hold: per plane the supervisor's samples, the truth of each cycle, the true G."""
    mass_f, height_f = MOCKS[mock]
    base = builtin_scenario(scenario).runs[0]
    run = dataclasses.replace(base, mock={'robot': robot_of(mass_f, height_f)}, seed=seed,
                              duration_s=3.0)
    spec = lockstep_spec(base)
    sup = dataclasses.replace(spec.supervisor, unstable_gains='warn', hold_excitation_rad=0.05)
    cycle, rig = build_cycle(dataclasses.replace(spec, run=run, supervisor=sup))
    mock_hw = rig.mock
    truth: dict[str, list[tuple[float, float, float, float]]] = {p: [] for p in PLANES}
    cycle.open(0.0)
    try:
        for k in range(CYCLES):
            cycle.step(k * 0.001)
            gt = mock_hw.truth()
            for plane in PLANES:
                left, right = PLANE_JOINTS[plane]
                applied = PLANE_SIGN[plane] * (gt.motor_torque_nm[JOINT_NAMES[left]]
                                               + gt.motor_torque_nm[JOINT_NAMES[right]])
                theta = getattr(gt, plane).theta_rad
                alpha = gt.ground_pitch_rad if plane == 'sagittal' else -gt.ground_roll_rad
                truth[plane].append((gt.time_s, theta, applied, alpha))
    finally:
        cycle.close()
    out = {}
    for plane in PLANES:
        samples = np.asarray(cycle.supervisor._ident[plane]._samples, dtype=float)
        tr = np.asarray(truth[plane])
        if np.max(np.abs(tr[:len(samples), 0] - samples[:, 0])) > 1e-9:
            msg = 'the truth and the samples are not at the same instants'
            raise RuntimeError(msg)
        out[plane] = {'samples': samples, 'truth': tr[:len(samples) + 1],
                      'g_true': rig.mock.physics.plane_params[plane].gravity_moment_nm}
    return out


def first_form(t: np.ndarray, th: np.ndarray, int_tau: np.ndarray,
               alpha: float | None = None) -> tuple[float, float]:
    """The first form of the fit: G and its 95 % half-width.

    Args:
        t: sample times, s.
        th: plane angle, rad.
        int_tau: the integral of the torque from t[0] at each sample, N m s.
        alpha: None: the columns -int sin(theta) and the offset T; else -int sin(theta +
            alpha), no offset.
    """
    h, step = 5, 20
    n = len(t)
    dt = np.diff(t)
    w = np.full(n, np.nan)
    w[h:-h] = (th[2 * h:] - th[:-2 * h]) / (t[2 * h:] - t[:-2 * h])

    def integral(v: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])

    i_sin = integral(np.sin(th + (alpha or 0.0)))
    i_sgn = integral(np.tanh(np.nan_to_num(w) / FIRST_FORM_SMOOTHING_RADPS))
    edges = np.arange(h, n - h, step)
    i, j = edges[:-1], edges[1:]
    cols = [w[j] - w[i], -(i_sin[j] - i_sin[i])]
    if alpha is None:
        cols.append(t[j] - t[i])
    cols += [th[j] - th[i], i_sgn[j] - i_sgn[i]]
    x = np.column_stack(cols)
    y = int_tau[j] - int_tau[i]
    sol, *_ = np.linalg.lstsq(x, y, rcond=None)
    r = y - x @ sol
    cov = float(r @ r) / (len(y) - x.shape[1]) * np.linalg.inv(x.T @ x)
    return float(sol[1]), Z95 * math.sqrt(float(cov[1, 1]))


def refits(hold: dict[str, np.ndarray | float]) -> dict[str, tuple[float, float]]:
    """Each variant's (G, half-width) for one plane of one hold."""
    s = hold['samples']
    tr = hold['truth']
    assert isinstance(s, np.ndarray) and isinstance(tr, np.ndarray)
    t, th, tau = s[:, 0], s[:, 1], s[:, 2]
    th_true = tr[:len(t), 1]
    dt = np.diff(t)
    int_cmd = np.concatenate([[0.0], np.cumsum(0.5 * (tau[1:] + tau[:-1]) * dt)])
    # the applied torque acts over [t_k-1, t_k]: recorded after the step ending at t_k
    int_applied = np.concatenate([[0.0], np.cumsum(tr[1:len(t), 2] * dt)])
    out = {'first': first_form(t, th, int_cmd),
           'first+applied': first_form(t, th, int_applied),
           'first+true_angle': first_form(t, th_true, int_applied),
           'first+sin(th+a)': first_form(t, th_true, int_applied, alpha=float(tr[0, 3]))}
    for name, angle, form in (('second', th, SECOND_FORM),
                              ('second+true_angle', th_true, SECOND_FORM),
                              ('third', th, THIRD_FORM), ('third+true_angle', th_true, THIRD_FORM),
                              ('now', th, {}), ('now+true_angle', th_true, {})):
        ident = HoldIdentifier(**form)
        for k in range(len(t)):
            ident.add(t[k], angle[k], 0.0, tau[k], s[k, 3], s[k, 4], 0.05)
        e = ident.estimate()
        out[name] = (e.gravity_moment_nm, e.gravity_moment_ci_nm)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--mock', nargs='+', default=['nominal'], choices=sorted(MOCKS))
    ap.add_argument('--scenario', nargs='+', default=['push', 'pilot-slope'],
                    choices=['push', 'pilot-slope'])
    ap.add_argument('--seeds', nargs='+', type=int, default=[0])
    a = ap.parse_args()
    table: dict[tuple[str, str, str], list[tuple[float, bool]]] = {}
    for scenario in a.scenario:
        for mock in a.mock:
            for seed in a.seeds:
                hold = record(mock, scenario, seed)
                for plane in PLANES:
                    g_true = float(hold[plane]['g_true'])  # type: ignore[arg-type]
                    fits = refits(hold[plane])
                    cells = []
                    for name in VARIANTS:
                        g, half = fits[name]
                        err = g / g_true - 1.0
                        table.setdefault((scenario, plane, name), []).append(
                            (err, abs(g - g_true) <= half))
                        cells.append(f'{name} {err:+.2%}')
                    print(f'{scenario:11s} {mock:9s} seed {seed} {plane:8s} '
                          + ', '.join(cells), flush=True)
    for (scenario, plane, name), rows in table.items():
        errs = [e for e, _ in rows]
        covered = sum(c for _, c in rows)
        print(f'{scenario:11s} {plane:8s} {name:17s} {min(errs):+.2%} to {max(errs):+.2%}, '
              f'the half-width covers {covered} of {len(rows)}')


if __name__ == '__main__':
    main()
