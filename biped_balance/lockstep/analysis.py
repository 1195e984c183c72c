"""Scenario-level figures over several runs: gc-vs-nogc CoP ratios, Fig. 14's band, who fell."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def cop_oscillation_m(result: Any, plane: str = 'x') -> float:
    """RMS of the CoP (x or y) about its mean from the control switch to the end, m.

    NaN when the balance law never ran or no CoP was trusted then.
    """
    switch = next((t for t, s, _ in result.transitions if s == 'balance'), None)
    if switch is None:
        return math.nan
    t = result.column('t_s')
    cop = result.column(f'cop_{plane}_m')[t >= switch]
    cop = cop[np.isfinite(cop)]
    if cop.size == 0:
        return math.nan
    return float(np.sqrt(np.mean((cop - cop.mean()) ** 2)))


def fell(result: Any) -> bool:
    """The robot lost its flat contact (tipped or fell) or the supervisor faulted."""
    return bool(result.summary['contact_lost'] or result.summary['fault'])


#: The paper's CoP limit of Secs. 4.3-4.4 ("0.06 m, the length from the ankle joint to the
#: foot end"), m; the mock's support polygon reaches 0.07 m.
PAPER_COP_LIMIT_M = 0.06


def _flatten_s(result: Any) -> float:
    times = result.spec.ground_pitch['times_s']
    return float(times[-1] - times[-2])


def gc_pairs(results: Sequence[Any]) -> dict[str, dict[str, Any]]:
    """CoP oscillation with and without the compensation, per pair `<prefix>-gc` / `-nogc`.

    Returns:
        prefix -> `cop_rms_gc_m`, `cop_rms_nogc_m` (`cop_oscillation_m`, sagittal),
        `cop_oscillation_ratio` (no-gc / gc), `max_abs_cop_x_gc_m`, `max_abs_cop_x_nogc_m`
        (from the control switch on), `gc_fell`, `nogc_fell`.
    """
    by_name = {r.spec.name: r for r in results}
    out: dict[str, dict[str, Any]] = {}
    for name, gc_run in by_name.items():
        if not name.endswith('-gc') or f'{name[:-3]}-nogc' not in by_name:
            continue
        prefix = name[:-3]
        nogc_run = by_name[f'{prefix}-nogc']
        gc = cop_oscillation_m(gc_run)
        nogc = cop_oscillation_m(nogc_run)
        out[prefix] = {
            'cop_rms_gc_m': gc, 'cop_rms_nogc_m': nogc,
            'cop_oscillation_ratio': nogc / gc if gc > 0 and math.isfinite(gc) else math.nan,
            'max_abs_cop_x_gc_m': gc_run.summary['max_abs_cop_x'],
            'max_abs_cop_x_nogc_m': nogc_run.summary['max_abs_cop_x'],
            'gc_fell': fell(gc_run), 'nogc_fell': fell(nogc_run)}
    return out


def align_input(result: Any) -> Any:
    """The report's alignment input of a lockstep run (ankle pitch and roll: both ankles' mean)."""
    from biped_balance.report.align import AlignInput

    t = result.column('t_s')
    pitch = 0.5 * (result.column('q_left_ankle_pitch') + result.column('q_right_ankle_pitch'))
    roll = 0.5 * (result.column('q_left_ankle_roll') + result.column('q_right_ankle_roll'))
    return AlignInput(result.spec.name, t, pitch, roll, t, result.column('cop_x_m'),
                      result.column('cop_y_m'))


def fig14_alignment(results: Sequence[Any], threshold_m: float = 0.05,
                    step_s: float = 0.005) -> dict[str, Any]:
    """Fig. 14 (c)(d) of lockstep runs: the survivors realigned on |CoP| > threshold_m.

    See `fig14_band`; the runs that fell are listed, never averaged.
    """
    alive = [r for r in results if not fell(r)]
    return fig14_band([align_input(r) for r in alive],
                      [r.spec.disturbance_time_s() for r in alive],
                      [r.spec.name for r in results if fell(r)], threshold_m, step_s)


def fig14_band(survivors: Sequence[Any], disturbances_s: Sequence[float | None],
               fell_names: Sequence[str] = (), threshold_m: float = 0.05,
               step_s: float = 0.005) -> dict[str, Any]:
    """Fig. 14 (c)(d): runs that survived, realigned on |CoP| > threshold_m, mean and band.

    As `biped-balance report` does it (`biped_balance.report.align`): the chosen time is
    0.5 s before the earliest disturbance, every run's origin its first |CoP| > threshold_m
    after it.

    Args:
        survivors: `AlignInput` of each run that kept balance (never one that fell).
        disturbances_s: each survivor's disturbance (flattening) time, s.
        fell_names: the runs that fell (listed only).
        threshold_m: the paper's 0.05 m.
        step_s: grid step, s.

    Returns:
        `aligned` (run names), `excluded` ([name, reason]), `fell`, `ref_s`,
        `mean_peak_cop_x_m` (signed peak of the mean), `band_max_abs_cop_x_m` (the band's
        largest |CoP x|), `band_beyond_paper_limit_s` (time the band is past
        +-PAPER_COP_LIMIT_M), `mean_final_cop_x_m` (the mean's last value).
    """
    from biped_balance.report.align import align
    from biped_balance.report.document import ALIGN_LEAD_S

    out: dict[str, Any] = {'fell': list(fell_names), 'aligned': [], 'excluded': [],
                           'ref_s': None, 'mean_peak_cop_x_m': None,
                           'band_max_abs_cop_x_m': None, 'band_beyond_paper_limit_s': None,
                           'mean_final_cop_x_m': None}
    if len(survivors) < 2 or any(d is None for d in disturbances_s):
        return out
    ref = min(float(d) for d in disturbances_s if d is not None) - ALIGN_LEAD_S
    aligned = align(list(survivors), 'threshold', ref, step_s, threshold_m)
    out.update(aligned=aligned.names, excluded=[list(e) for e in aligned.excluded], ref_s=ref)
    if aligned.tau_s.size and 'cop_x_m' in aligned.mean:
        mean = aligned.mean['cop_x_m']
        low, high = aligned.low['cop_x_m'], aligned.high['cop_x_m']
        edge = np.fmax(np.abs(low), np.abs(high))
        beyond = np.isfinite(edge) & (edge > PAPER_COP_LIMIT_M)
        finite = np.isfinite(mean)
        out.update(
            mean_peak_cop_x_m=float(mean[np.nanargmax(np.abs(mean))]) if finite.any() else None,
            band_max_abs_cop_x_m=float(np.nanmax(edge)) if np.isfinite(edge).any() else None,
            band_beyond_paper_limit_s=float(np.count_nonzero(beyond) * step_s),
            mean_final_cop_x_m=float(mean[finite][-1]) if finite.any() else None)
    return out


def compare_runs(scenario: str, results: Sequence[Any]) -> dict[str, Any]:
    """The scenario's cross-run figures ({} for one-run scenarios).

    gc-vs-nogc: per pair of runs (`sec43-6.3deg`, `sec43-5deg`, `sec33-effect`) the
    `gc_pairs` figures. reproducibility: `fig14_alignment`. flatten-speed: `fell` and
    `survived` (run names, fastest first) and `slowest_survived`.
    """
    if scenario == 'gc-vs-nogc':
        return gc_pairs(results)
    if scenario == 'reproducibility' and results:
        return fig14_alignment(results)
    if scenario == 'flatten-speed' and results:
        ordered = sorted(results, key=_flatten_s)
        return {'fell': [r.spec.name for r in ordered if fell(r)],
                'survived': [r.spec.name for r in ordered if not fell(r)],
                'slowest_survived': not fell(ordered[-1])}
    return {}
