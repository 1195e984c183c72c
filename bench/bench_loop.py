"""Step and push tolerance of the paper's law and the constrained law, by bisection in lockstep.

The laws (`LAWS`): `paper`, `constrained` (as shipped: its ground and push observers on,
the defaults `ground_observer: on`, `push_observer: on`), `constrained_no_ground`
(`ground_observer: off`) and `constrained_no_push` (`push_observer: off`: the law before the
push observer).

`loop.max_step_rad.<law>`: the largest sudden sagittal slope step (ground pitch ramped over
`STEP_RAMP_S`, 0.5 s into BALANCE) the mock robot survives in both signs, i.e. the smaller
of the two signs' figures (`...toe_down` / `...toe_up` print each); `loop.max_push_n.<law>`
the same for a push on the body's CoM along x, applied within `PUSH_RAMP_S` and held.
Survived: the supervisor never leaves BALANCE (no fall, no lost contact) to the run's end.
`loop.no_tip_step_rad` and `loop.no_tip_push_n` are the bounds of the mock's model
(`balance_controller.control_law.constrained`). Each bisection starts from a bracket
[0, hi] whose hi must fall (checked; if it survives, hi is reported as a lower bound);
quick mode bisects twice and the positive sign only (toe down, forward), full mode six
times and both signs (`BRACKETS`). The plot of the
largest step each law survives is written to `BENCH_LOOP_PLOT` (default
`<tmp>/bench_loop_max_step.png`) and its path printed on stderr. Figures are printed,
never asserted.
"""

from __future__ import annotations

import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The ground pitch ramp of a "sudden" step, s: shorter than the body's fall time constant
#: sqrt(I / M g L) = 0.14 s; a 1 ms ramp moves the encoders faster than the bridge's jump
#: check allows, and a 30 ms one shakes the mock's ground-rate model (docs).
STEP_RAMP_S = 0.1
#: The push's rise time, s.
PUSH_RAMP_S = 0.01
#: When the disturbance starts, s (HOLD 2 s, then 0.5 s of BALANCE).
START_S = 2.5
#: Simulated time after the disturbance, s.
AFTER_S = 3.0
LAWS = ('paper', 'constrained', 'constrained_no_ground', 'constrained_no_push')
#: What each of `LAWS` sets in the run: the paper's law, the constrained law as shipped
#: (its ground observer on: its PD on the observed body angle in space; its push observer
#: on: a sudden external moment on the body fed forward; docs/constrained-law.md), the
#: constrained law with the ground observer off (its PD on the ankle angle), and with the
#: push observer off.
LAW_OPTIONS: dict[str, dict[str, str]] = {
    'paper': {'control_law': 'paper'},
    'constrained': {'control_law': 'constrained'},
    'constrained_no_ground': {'control_law': 'constrained', 'ground_observer': 'off'},
    'constrained_no_push': {'control_law': 'constrained', 'push_observer': 'off'},
}
#: The bisection's brackets [0, hi] (hi: a step, rad, and a push, N, both laws fall at; a
#: step of the supervisor's 0.5 rad ankle limit leaves an upright body's ankle at the limit,
#: beyond it only a body leaning into the slope within the ramp stays inside): full mode
#: bisects a step six times (7.8 mrad) and a push eight (0.0625 N: finer than the 0.25 N it
#: was, which could not tell 10.5 N from the 10.53 N of 0.8x the no-tip bound), quick mode
#: twice (50 mrad, 3 N).
BRACKETS = {'step': 0.5, 'push': 16.0}
BRACKETS_QUICK = {'step': 0.2, 'push': 12.0}
HALVINGS = {'step': 6, 'push': 8}
HALVINGS_QUICK = {'step': 2, 'push': 2}


@dataclass(frozen=True)
class Trial:
    """One lockstep run: a law, a disturbance kind and its signed size."""

    law: str
    kind: str  # 'step' (rad) or 'push' (N)
    size: float


def _spec(trial: Trial) -> Any:
    from biped_balance.lockstep.scenarios import RunSpec

    ramp = STEP_RAMP_S if trial.kind == 'step' else PUSH_RAMP_S
    profile = {'times_s': [0.0, START_S, START_S + ramp], 'values': [0.0, 0.0, trial.size]}
    key = 'ground_pitch' if trial.kind == 'step' else 'push_x'
    return RunSpec(name=f'{trial.kind}-{trial.law}-{trial.size:+.4f}',
                   duration_s=START_S + AFTER_S, **LAW_OPTIONS[trial.law], **{key: profile})


def survives(trial: Trial, keep: bool = False) -> tuple[bool, Any]:
    """Run a trial; (survived, its RunResult when `keep`, else None)."""
    from biped_balance.lockstep.runner import LockstepRunner

    result = LockstepRunner(_spec(trial), stage_timing=False).run()
    ok = result.survived
    return ok, (result if keep else None)


def _survives(trial: Trial) -> bool:
    return survives(trial)[0]


def bisect(law: str, kind: str, sign: float, hi: float, steps: int) -> float:
    """The largest |size| in [0, hi] the law survives, to hi / 2**steps (a lower bound)."""
    lo = 0.0
    if _survives(Trial(law, kind, sign * hi)):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if _survives(Trial(law, kind, sign * mid)):
            lo = mid
        else:
            hi = mid
    return lo


def _bisect_args(args: tuple[str, str, float, float, int]) -> float:
    return bisect(*args)


def _plot(results: dict[str, Any], sizes: dict[str, float], path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from biped_balance.lockstep.runner import COL

    col = COL
    fig, axes = plt.subplots(3, len(results), figsize=(5.5 * len(results), 7.5), sharex=True,
                             squeeze=False)
    for j, (law, result) in enumerate(results.items()):
        s = result.series
        t = s[:, col['t_s']]
        ax = axes[0][j]
        ax.plot(t, s[:, col['ground_pitch_rad']], label='ground pitch')
        ax.plot(t, s[:, col['true_ankle_pitch_rad']], label='ankle pitch (truth)')
        ax.set_ylabel('rad')
        ax.set_title(f'{law} law: largest step survived {sizes[law]:+.3f} rad')
        ax.legend(loc='best', fontsize=8)
        ax = axes[1][j]
        ax.plot(t, 1e3 * s[:, col['true_cop_x_m']], label='CoP x (truth)')
        ax.set_ylabel('mm')
        ax.legend(loc='best', fontsize=8)
        ax = axes[2][j]
        ax.plot(t, s[:, col['sagittal_torque_nm']], label='sagittal torque')
        ax.set_ylabel('N·m')
        ax.set_xlabel('t, s')
        ax.legend(loc='best', fontsize=8)
        for row in axes:
            row[j].set_xlim(START_S - 0.5, START_S + AFTER_S)
            row[j].grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(quick: bool) -> list[dict]:
    """Return the tolerance figures (printed by bench/run.py, never asserted)."""
    from balance_controller.control_law.constrained import no_tip_push_n, no_tip_step_rad
    from biped_balance.lockstep.scenarios import RunSpec
    from biped_balance.loop.spec import mock_plane_params

    params = mock_plane_params(RunSpec(name='model'))['sagittal']
    halvings = HALVINGS_QUICK if quick else HALVINGS
    brackets = BRACKETS_QUICK if quick else BRACKETS
    signs = (1.0,) if quick else (1.0, -1.0)
    jobs = [(law, kind, sign, hi, halvings[kind])
            for law in LAWS for kind, hi in brackets.items() for sign in signs]
    with ProcessPoolExecutor(max_workers=2) as pool:
        found = list(pool.map(_bisect_args, jobs))
    got = {(law, kind, sign): value
           for (law, kind, sign, _, _), value in zip(jobs, found, strict=True)}
    rows: list[dict] = []
    names = {('step', 1.0): 'toe_down', ('step', -1.0): 'toe_up', ('push', 1.0): 'forward',
             ('push', -1.0): 'backward'}
    for kind, unit in (('step', 'rad'), ('push', 'n')):
        for law in LAWS:
            both = [got[(law, kind, s)] for s in signs]
            rows.append({'name': f'loop.max_{kind}_{unit}.{law}', 'value': min(both),
                         'unit': 'rad' if kind == 'step' else 'N'})
            for s in signs:
                rows.append({'name': f'loop.max_{kind}_{unit}.{law}.{names[(kind, s)]}',
                             'value': got[(law, kind, s)],
                             'unit': 'rad' if kind == 'step' else 'N'})
    rows.append({'name': 'loop.no_tip_step_rad', 'value': no_tip_step_rad(params),
                 'unit': 'rad'})
    rows.append({'name': 'loop.no_tip_push_n', 'value': no_tip_push_n(params), 'unit': 'N'})
    rows.append({'name': 'loop.bisection_resolution_rad',
                 'value': brackets['step'] / 2 ** halvings['step'], 'unit': 'rad'})
    rows.append({'name': 'loop.bisection_resolution_n',
                 'value': brackets['push'] / 2 ** halvings['push'], 'unit': 'N'})
    # the plot: the largest toe-down step each law survives
    sizes = {law: got[(law, 'step', 1.0)] for law in LAWS}
    results = {law: survives(Trial(law, 'step', sizes[law]), keep=True)[1] for law in LAWS}
    path = Path(os.environ.get('BENCH_LOOP_PLOT', '')
                or Path(tempfile.gettempdir()) / 'bench_loop_max_step.png')
    _plot(results, sizes, path)
    print(f'bench_loop: plot {path}', file=sys.stderr)
    return rows


if __name__ == '__main__':
    for row in run(quick='--quick' in sys.argv):
        print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
