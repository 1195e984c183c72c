"""Gain validation of the supervisor: finite, non-negative, Routh-Hurwitz stable when linearised."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Protocol

import numpy as np

from balance_controller.analysis.stability import (
    Load,
    analyze_law,
    linearized_matrix,
    loop_from_law,
)
from balance_controller.control_law.laws import BalanceLaw
from biped_common.model.params import PlaneParams

#: The gains that must be finite and >= 0.
GAIN_NAMES: tuple[str, str, str] = ('kd', 'kp', 'kf')

#: Largest |lambda| * T of the linearised closed loop sampled at period T. The continuous
#: Routh test has no upper bound on the gains; the 1 kHz loop with its one-cycle delay has:
#: at |lambda| T = 0.3 the delay already costs 17 degrees of phase at that mode.
MAX_MODE_TIMES_PERIOD = 0.3

#: Largest compensation amplitude G accepted, as a multiple of the model's M g L.
MAX_GRAVITY_MOMENT_FACTOR = 2.0


def _routh_failures(p3: float, p2: float, p1: float, p0: float) -> list[str]:
    """The Routh-Hurwitz conditions of p3 s^3 + p2 s^2 + p1 s + p0 that fail, as text."""
    out = []
    if not p2 > 0.0:
        out.append(f'p2 = Kd l - Kf I = {p2:.4g} <= 0')
    if not p1 > 0.0:
        out.append(f'p1 = (C_f + Kp + rho C_comp - C_g) l = {p1:.4g} <= 0')
    if not p0 > 0.0:
        out.append(f'p0 = Kf (C_g - C_f) = {p0:.4g} <= 0')
    if not p2 * p1 > p0 * p3:
        out.append(f'p2 p1 = {p2 * p1:.4g} <= p0 p3 = {p0 * p3:.4g}')
    return out


def gain_value_refusal(plane: str, law: BalanceLaw, params: PlaneParams | None = None, *,
                       fall_angle_limit_rad: float | None = None) -> str | None:
    """Why the gains or setpoints of `law` are refused outright, or None.

    Gains must be finite and >= 0. With `params` and `fall_angle_limit_rad` the setpoints
    are held to what the robot can stand on: |theta_d| and |dalpha| within the fall limit,
    |P_d| strictly inside the foot (< l), G at most `MAX_GRAVITY_MOMENT_FACTOR` M g L.
    """
    for name in GAIN_NAMES:
        value = getattr(law, name)
        if isinstance(value, bool) or not math.isfinite(value) or value < 0.0:
            return f'{plane}: {name} must be finite and >= 0, got {value!r}'
    if fall_angle_limit_rad is not None:
        for name in ('theta_d_rad', 'dalpha_rad'):
            value = getattr(law, name)
            if abs(value) > fall_angle_limit_rad:
                return (f'{plane}: |{name}| must be <= fall_angle_limit_rad '
                        f'{fall_angle_limit_rad:g} rad, got {value:g}')
    if params is not None:
        half = params.foot_half_length_m
        if abs(law.pd_m) >= half:
            return (f'{plane}: |pd_m| must be < the foot half length {half:g} m (inside the '
                    f'support), got {law.pd_m:g}')
        g_max = MAX_GRAVITY_MOMENT_FACTOR * params.gravity_moment_nm
        if law.gravity_moment_nm is not None and law.gravity_moment_nm > g_max:
            return (f'{plane}: gravity_moment_nm must be <= {g_max:.4g} N·m '
                    f'({MAX_GRAVITY_MOMENT_FACTOR:g} x the model M g L), '
                    f'got {law.gravity_moment_nm:g}')
    return None


def sampling_refusal(plane: str, law: BalanceLaw, params: PlaneParams, *, period_s: float,
                     damping_nms_per_rad: float = 0.0, load: Load | None = None) -> str | None:
    """Why `law` is too fast for a loop sampled every `period_s`, or None.

    The fastest eigenvalue of the linearised closed loop (the matrix of (24), corrected,
    as in `stability_refusal`) must satisfy |lambda| * period_s <= MAX_MODE_TIMES_PERIOD:
    large K_p or K_d pass Routh-Hurwitz (continuous time) but make the sampled loop with
    its one-cycle delay ring or diverge (K_p = 1e5 rocked the mock robot heel to toe).
    """
    load = Load() if load is None else load
    linear = dataclasses.replace(law, kd=law.kd + damping_nms_per_rad, pd_m=0.0)
    flat = dataclasses.replace(params, ankle_height_m=0.0)
    try:
        loop = loop_from_law(linear, flat, load)
        matrix = linearized_matrix(flat, loop.gains, load, loop.rho)
        fastest = float(np.max(np.abs(np.linalg.eigvals(matrix))))
    except (ValueError, np.linalg.LinAlgError) as exc:
        return f'{plane}: the linear analysis refused the gains: {exc}'
    if not math.isfinite(fastest) or fastest * period_s > MAX_MODE_TIMES_PERIOD:
        return (f'{plane}: gains too fast for the {1.0 / period_s:g} Hz loop: the fastest '
                f'closed-loop mode |lambda| = {fastest:.4g} rad/s gives |lambda| T = '
                f'{fastest * period_s:.3g} > {MAX_MODE_TIMES_PERIOD:g}')
    return None


def stability_refusal(plane: str, law: BalanceLaw, params: PlaneParams, *,
                      damping_nms_per_rad: float = 0.0, load: Load | None = None) -> str | None:
    """Why the linearised loop of `law` on `params` is not stable, or None if it is.

    The loop linearised by the analysis core (`analyze_law`, the paper's (25) with the
    errata: docs/conventions.md) must be Routh-Hurwitz stable. The linearisation is the paper's:
    the ankle on the sole (``ankle_height_m`` taken as 0), P_d taken as 0 (it only moves
    the operating point), the plant's joint viscous damping added to K_d (the drives'
    friction acts as a damping of the plane; without it the paper's K_d = 0.001 is
    unstable). With K_f = 0 the integral is not fed back: the loop is then judged on
    ``p3 s^2 + p2 s + p1``.

    Args:
        plane: the plane's name, for the message ('sagittal' or 'frontal').
        law: the law to check (its gains finite and >= 0, see `gain_value_refusal`).
        params: the plane's model parameters.
        damping_nms_per_rad: viscous damping of the plane's drives (both ankles), N·m·s/rad.
        load: the operating point (default: flat ground, no push).

    Returns:
        None if stable, else '<plane>: <reason>' (the failing Routh conditions and the
        critical K_f for these K_d, K_p when the analysis gives one).
    """
    load = Load() if load is None else load
    linear = dataclasses.replace(law, kd=law.kd + damping_nms_per_rad, pd_m=0.0)
    flat = dataclasses.replace(params, ankle_height_m=0.0)
    try:
        report = analyze_law(flat, linear, load)
    except ValueError as exc:
        return f'{plane}: the linear analysis refused the gains: {exc}'
    if law.kf == 0.0:
        if report.p2 > 0.0 and report.p1 > 0.0:
            return None
        fails = _routh_failures(report.p3, report.p2, report.p1, 1.0)[:2]
        return (f'{plane}: gains make the linearised loop unstable (K_f = 0, PD part): '
                + '; '.join(fails))
    if report.routh_stable:
        return None
    fails = _routh_failures(report.p3, report.p2, report.p1, report.p0)
    crit = report.kf_critical
    crit_text = (f'; critical K_f = {crit:.4g} for Kd = {law.kd:g} (+ {damping_nms_per_rad:g}'
                 f' damping), Kp = {law.kp:g}' if math.isfinite(crit) and crit > 0.0
                 else '; no K_f > 0 is stable for these Kd, Kp')
    return (f'{plane}: gains make the linearised loop unstable (Routh-Hurwitz: '
            + '; '.join(fails) + crit_text + ')')


def gain_refusal(plane: str, law: BalanceLaw, params: PlaneParams, *,
                 damping_nms_per_rad: float = 0.0, load: Load | None = None) -> str | None:
    """Why `law` is refused for `plane` (bad gain values, then stability), or None."""
    reason = gain_value_refusal(plane, law)
    if reason is None:
        reason = stability_refusal(plane, law, params, damping_nms_per_rad=damping_nms_per_rad,
                                   load=load)
    return reason


class GainsTarget(Protocol):
    """What `apply_gains` changes: a supervisor's laws and its validated `set_gains`."""

    @property
    def laws(self) -> Mapping[str, BalanceLaw]:
        """The accepted law of each plane."""
        ...

    def set_gains(self, plane: str, **gains: float) -> str | None:
        """Change the law of `plane`; the refusal reason or None."""
        ...


def apply_gains(supervisor: GainsTarget, changes: Mapping[str, Mapping[str, float]]
                ) -> str | None:
    """Apply gain changes of one or both planes atomically; the refusal reason or None."""
    done: list[tuple[str, dict[str, float]]] = []
    for plane, gains in changes.items():
        old = {k: float(getattr(supervisor.laws[plane], k)) for k in gains}
        reason = supervisor.set_gains(plane, **gains)
        if reason is not None:
            for p, previous in done:  # undo the planes already changed
                supervisor.set_gains(p, **previous)
            return reason
        done.append((plane, old))
    return None
