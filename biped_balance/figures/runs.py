"""Running one curve of a figure and the numbers it is summarised by."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from balance_controller.analysis import Load, analyze_law
from balance_controller.simulation import SimulationResult, simulate
from biped_balance.figures.specs import Curve

#: One CSV / plot sample every this many 1 ms steps (the summaries use every step).
RECORD_EVERY = 10

#: `swing_end` is measured over this final fraction of a run (5 s of the 15 s runs).
END_FRACTION = 1.0 / 3.0


def inverse_response_rad(time_s: np.ndarray, theta_rad: np.ndarray) -> float:
    """Largest excursion of theta opposite to its final displacement from theta(0), rad.

    Args:
        time_s: sample times (unused except for shape checks).
        theta_rad: the angle series.

    Returns:
        max(0, max_t(-sign(d) * (theta(t) - theta(0)))) with d = theta(end) - theta(0).
    """
    theta = np.asarray(theta_rad, dtype=float)
    if theta.shape != np.asarray(time_s).shape or theta.size < 2:
        msg = 'time_s and theta_rad must be 1-D series of the same length (>= 2)'
        raise ValueError(msg)
    displacement = theta[-1] - theta[0]
    if displacement == 0.0:
        return 0.0
    return float(max(0.0, np.max(-np.sign(displacement) * (theta - theta[0]))))


def run_curve(curve: Curve, duration_s: float, dt_s: float = 0.001) -> SimulationResult:
    """Simulate one curve (the summary uses every step, the series every RECORD_EVERY).

    One scalar run per curve: with 1-6 curves per figure, `simulate_batch` costs more than
    the single runs it replaces (measured: fig4's 5 runs 1.0 s in a batch, 0.27 s single;
    all 21 law (2) runs of 15 s in one batch 1.34 s, about 1.1 s single), so the figures
    stay on `simulate`.

    Args:
        curve: the run (its params say which contact model).
        duration_s: run length, s.
        dt_s: RK4 step, s.

    Returns:
        The simulation result.
    """
    return simulate(curve.params, curve.law, slope=curve.slope, duration_s=duration_s,
                    dt_s=dt_s, record_every=RECORD_EVERY)


def run_summary(result: SimulationResult) -> dict[str, Any]:
    """Key numbers of one run under one contact model.

    Args:
        result: the simulation.

    Returns:
        The simulator's summary (`SUMMARY_KEYS`, which carries fell and fall_time) plus
        stationary_angle, inverse_response, max_abs_theta and swing_end: half the
        peak-to-peak of theta over the last END_FRACTION of the recorded series (~0 for a
        run at rest, the remaining oscillation amplitude otherwise; None if the robot fell,
        its state being frozen).
    """
    row: dict[str, Any] = dict(result.summary)
    row['stationary_angle'] = result.stationary_angle_rad
    row['inverse_response'] = inverse_response_rad(result.time_s, result.theta_rad)
    theta = np.asarray(result.theta_rad, dtype=float)
    time_s = np.asarray(result.time_s, dtype=float)
    row['max_abs_theta'] = float(np.max(np.abs(theta)))
    late = theta[time_s >= time_s[-1] * (1.0 - END_FRACTION)]
    row['swing_end'] = None if result.fell else float(0.5 * (np.max(late) - np.min(late)))
    return row


def curve_summary(curve: Curve, results: Mapping[str, SimulationResult]) -> dict[str, Any]:
    """Key numbers of one curve: per contact model, plus the linear gain margin.

    Args:
        curve: the run.
        results: contact model name -> its simulation (normally both CONTACT_MODELS).

    Returns:
        A dict with 'label', 'gain_margin' and 'routh_stable' (the linear analysis at the
        final slope, the same for both models) and one `run_summary` per contact model.
    """
    row: dict[str, Any] = {'label': curve.label}
    final_alpha = curve.slope.final_value
    try:
        report = analyze_law(curve.params, curve.law, Load(ground_tilt_rad=final_alpha))
        row['gain_margin'] = report.gain_margin
        row['routh_stable'] = report.routh_stable
    except ValueError:
        row['gain_margin'] = math.nan
        row['routh_stable'] = None
    for model, result in results.items():
        row[model] = run_summary(result)
    return row


def unilateral_events(result: SimulationResult) -> dict[str, float | None]:
    """The instants a unilateral run loses contact and falls (None if never).

    Args:
        result: a run.

    Returns:
        {'contact_lost': s or None, 'fell': s or None}.
    """
    return {'contact_lost': result.summary['contact_lost_time'],
            'fell': result.fall_time_s if result.fell else None}
