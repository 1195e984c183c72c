"""Gain validation of the supervisor: finite, non-negative, Routh-Hurwitz stable when linearised."""

from __future__ import annotations

import dataclasses
import math

from balance_controller.analysis.stability import Load, analyze_law
from balance_controller.control_law.laws import BalanceLaw
from balance_controller.model.params import PlaneParams

#: The gains that must be finite and >= 0.
GAIN_NAMES: tuple[str, str, str] = ('kd', 'kp', 'kf')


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


def gain_value_refusal(plane: str, law: BalanceLaw) -> str | None:
    """Why the gains of `law` are refused outright (non-finite or negative), or None."""
    for name in GAIN_NAMES:
        value = getattr(law, name)
        if not math.isfinite(value) or value < 0.0:
            return f'{plane}: {name} must be finite and >= 0, got {value!r}'
    return None


def stability_refusal(plane: str, law: BalanceLaw, params: PlaneParams, *,
                      damping_nms_per_rad: float = 0.0, load: Load | None = None) -> str | None:
    """Why the linearised loop of `law` on `params` is not stable, or None if it is.

    The loop linearised by the analysis core (`analyze_law`, the paper's (25) with the
    errata of DESIGN §9) must be Routh-Hurwitz stable. The linearisation is the paper's:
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
