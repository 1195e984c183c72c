"""Many closed-loop runs at once: the same equations on numpy arrays, one lane per parameter set."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balance_controller.control_law.kernels import cop_error, force_error, law_torque
from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.model.dynamics import (
    edge_forces,
    flat_constants,
    flat_dynamics,
    landing_omega,
    model_constants,
    pivot_dynamics,
)
from balance_controller.model.loads import PiecewiseLinearProfile, as_profile
from balance_controller.model.params import PlaneParams
from balance_controller.model.stepper import FALLEN, FLAT, ON_HEEL, ON_TOE
from balance_controller.simulation.single import (
    SETTLING_FLOOR_RAD,
    SETTLING_FRACTION,
    SUMMARY_KEYS,
    check_timing,
    final_stationary_angle,
)

_PARAM_FIELDS = frozenset(
    f.name for f in dataclasses.fields(PlaneParams) if f.init and f.name != 'bilateral_contact'
)
_LAW_FIELDS = frozenset(f.name for f in dataclasses.fields(BalanceLaw) if f.name != 'kind')
_CHUNK_STEPS = 500


@dataclass
class BatchResult:
    """Per-lane summaries and, optionally, decimated time series of a batch.

    Attributes:
        summaries: one dict per lane with exactly the keys of `SUMMARY_KEYS`.
        summary_arrays: the same as arrays (None -> nan for the time keys).
        stationary_angle_rad: analytic stationary angle per lane for its final load.
        fell: per lane, reached FALLEN.
        fall_time_s: per lane, when (nan if not).
        time_s: sample times of the series (empty if no series were asked for).
        series: name -> (samples, lanes) array, for theta_rad, dtheta_radps, tau_nm, heel_n,
            toe_n, integral, foot_angle_rad, contact (empty dict if no series).
    """

    summaries: list[dict[str, Any]]
    summary_arrays: dict[str, np.ndarray]
    stationary_angle_rad: np.ndarray
    fell: np.ndarray
    fall_time_s: np.ndarray
    time_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    series: dict[str, np.ndarray] = field(default_factory=dict)


def _lane_count(lanes: Mapping[str, Any], loads: Mapping[str, Any]) -> int:
    counts = set()
    for name, values in lanes.items():
        arr = np.asarray(values, dtype=float)
        if arr.ndim != 1:
            msg = f'lane values of {name!r} must be a 1-D sequence, got shape {arr.shape}'
            raise ValueError(msg)
        counts.add(arr.shape[0])
    for name, value in loads.items():
        if _is_per_lane(value):
            counts.add(len(value))
        del name
    if len(counts) > 1:
        msg = f'per-lane sequences have different lengths: {sorted(counts)}'
        raise ValueError(msg)
    n = counts.pop() if counts else 1
    if n < 1:
        msg = 'a batch needs at least one lane'
        raise ValueError(msg)
    return n


def _column(values: Sequence[float]) -> float | np.ndarray:
    """A per-lane constant: a plain float when all lanes share it (cheaper to broadcast)."""
    arr = np.asarray(values, dtype=float)
    if arr.size and np.all(arr == arr[0]):
        return float(arr[0])
    return arr


def _is_per_lane(value: Any) -> bool:
    if isinstance(value, (int, float, PiecewiseLinearProfile)):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 1
    if isinstance(value, Sequence) and value:
        first = value[0]
        return isinstance(first, (int, float, PiecewiseLinearProfile, np.floating)) or (
            isinstance(first, Sequence) and len(first) > 0 and not isinstance(first[0], float)
            and isinstance(first[0], Sequence))
    return False


def _lane_profiles(value: Any, name: str, n: int) -> list[PiecewiseLinearProfile]:
    if _is_per_lane(value):
        return [as_profile(v if not isinstance(v, np.floating) else float(v), f'{name}[{i}]')
                for i, v in enumerate(value)]
    profile = as_profile(value, name)
    return [profile] * n


def _sample_lanes(profiles: list[PiecewiseLinearProfile], t: np.ndarray, left: bool
                  ) -> np.ndarray:
    """Values of per-lane profiles at times t: shape (len(t), lanes)."""
    unique: dict[int, int] = {}
    rows = []
    index = np.empty(len(profiles), dtype=np.intp)
    for lane, prof in enumerate(profiles):
        key = id(prof)
        if key not in unique:
            unique[key] = len(rows)
            rows.append(prof.sample(t, left=left))
        index[lane] = unique[key]
    return np.stack(rows, axis=1)[:, index]


def simulate_batch(
    params: PlaneParams | None = None,
    law: BalanceLaw | None = None,
    lanes: Mapping[str, Sequence[float] | np.ndarray] | None = None,
    *,
    slope: Any = 0.0,
    push_x: Any = 0.0,
    push_z: Any = 0.0,
    duration_s: float = 15.0,
    dt_s: float = 0.001,
    record_every: int | None = None,
) -> BatchResult:
    """Run many closed loops at once with numpy (the same equations as `simulate`).

    Args:
        params: base model parameters.
        law: base law (its kind is shared by all lanes).
        lanes: per-lane overrides: keys are `BalanceLaw` fields (kd, kp, kf, theta_d_rad,
            fd_n, pd_m, dalpha_rad, gravity_moment_nm, torque_limit_nm, integral_limit) or
            numeric `PlaneParams` fields (body_inertia_kgm2, foot_mass_kg, ...); values are
            equal-length 1-D sequences. Each lane is validated as a PlaneParams/BalanceLaw.
        slope: slope alpha, rad: shared (a number, a profile, (time, value) pairs) or per
            lane (a sequence of numbers or profiles).
        push_x: extra force on the body CoM along +x, N (shared or per lane).
        push_z: extra force on the body CoM along +z, N (shared or per lane).
        duration_s: run length, s.
        dt_s: RK4 step, s.
        record_every: keep series every this many steps; None (default) keeps none (only
            the summaries: memory independent of the run length).

    Returns:
        A `BatchResult`.

    Raises:
        ValueError: bad lane values or parameters, naming the lane and the reason.
    """
    params = PlaneParams() if params is None else params
    law = BalanceLaw() if law is None else law
    if not isinstance(params, PlaneParams) or not isinstance(law, BalanceLaw):
        msg = 'params must be a PlaneParams and law a BalanceLaw'
        raise ValueError(msg)
    lanes = dict(lanes or {})
    for name in lanes:
        if name not in _PARAM_FIELDS and name not in _LAW_FIELDS:
            msg = (f'unknown lane parameter {name!r}; use a BalanceLaw field '
                   f'({", ".join(sorted(_LAW_FIELDS))}) or a numeric PlaneParams field')
            raise ValueError(msg)
    steps = check_timing(duration_s, dt_s)
    if record_every is not None and (not isinstance(record_every, int) or record_every < 1):
        msg = f'record_every must be None or an int >= 1, got {record_every!r}'
        raise ValueError(msg)
    n = _lane_count(lanes, {'slope': slope, 'push_x': push_x, 'push_z': push_z})
    values = {name: np.asarray(v, dtype=float) for name, v in lanes.items()}
    lane_params = []
    lane_laws = []
    for i in range(n):
        p_kw = {k: float(v[i]) for k, v in values.items() if k in _PARAM_FIELDS}
        l_kw = {k: float(v[i]) for k, v in values.items() if k in _LAW_FIELDS}
        try:
            lane_params.append(dataclasses.replace(params, **p_kw) if p_kw else params)
            lane_laws.append(dataclasses.replace(law, **l_kw) if l_kw else law)
        except ValueError as exc:
            msg = f'lane {i}: {exc}'
            raise ValueError(msg) from exc
    slopes = _lane_profiles(slope, 'slope', n)
    pushes_x = _lane_profiles(push_x, 'push_x', n)
    pushes_z = _lane_profiles(push_z, 'push_z', n)

    k = tuple(_column(col) for col in zip(*(model_constants(p) for p in lane_params),
                                          strict=True))
    coeffs = tuple(_column(col) for col in zip(*(law_coefficients(lw, p) for lw, p in
                                                 zip(lane_laws, lane_params, strict=True)),
                                               strict=True))
    cop_form = law.kind.cop_form
    fd = _column([lw.fd_n for lw in lane_laws])
    pd = _column([lw.pd_m for lw in lane_laws])
    sat = np.array([lw.torque_limit_nm if lw.torque_limit_nm is not None else np.inf
                    for lw in lane_laws])
    zlim = np.array([lw.integral_limit if lw.integral_limit is not None else np.inf
                     for lw in lane_laws])
    use_sat = bool(np.isfinite(sat).any())
    windup = use_sat or bool(np.isfinite(zlim).any())
    kf = coeffs[3]
    half = k[4]
    kflat = flat_constants(k)
    mass = _column([p.body_mass_kg for p in lane_params])
    grav = _column([p.gravity_mps2 for p in lane_params])
    bilateral = np.array([p.bilateral_contact for p in lane_params])
    fall_foot = np.array([p.fall_foot_angle_rad for p in lane_params])
    fall_body = np.array([p.fall_body_angle_rad for p in lane_params])
    end_s = steps * dt_s
    target = np.array([final_stationary_angle(p, lw, s, px, pz, end_s) for p, lw, s, px, pz in
                       zip(lane_params, lane_laws, slopes, pushes_x, pushes_z, strict=True)])

    sin = np.sin
    cos = np.cos
    where = np.where

    def pivot_masks(contact: np.ndarray) -> tuple[np.ndarray, ...] | None:
        on_toe = contact == ON_TOE
        on_heel = contact == ON_HEEL
        pivot = on_toe | on_heel
        if not pivot.any():
            return None
        return on_toe, on_heel, pivot, where(on_heel, -half, half)

    def stage(theta: np.ndarray, omega: np.ndarray, phi: np.ndarray, dphi: np.ndarray,
              z: np.ndarray, fx: np.ndarray, fy: np.ndarray,
              masks: tuple[np.ndarray, ...] | None, reactions: bool = True
              ) -> tuple[Any, ...]:
        # -> (theta'', phi'', integrand, tau, F_H - F_T, F_H + F_T, tangential); with
        # reactions=False (force form, flat lanes only) the last two may be None.
        s = sin(theta)
        c = cos(theta)
        tau = law_torque(s, c, theta, omega, z, coeffs)
        raw = tau
        if use_sat:
            tau = np.clip(tau, -sat, sat)
        dd, diff, total, tan = flat_dynamics(s, c, omega, tau, fx, fy, kflat,
                                             reactions or masks is not None)
        ddphi = 0.0
        if masks is not None:
            on_toe, _on_heel, pivot, pivot_x = masks
            ddp, ddphi_p, normal, tanp = pivot_dynamics(
                s, c, sin(phi), cos(phi), omega, dphi, tau, fx, fy, pivot_x, k)
            dd = where(pivot, ddp, dd)
            ddphi = where(pivot, ddphi_p, 0.0)
            diff = where(pivot, where(on_toe, -normal, normal), diff)
            total = where(pivot, normal, total)
            tan = where(pivot, tanp, tan)
        e = cop_error(diff, total, half, pd) if cop_form else force_error(diff, fd)
        if windup:
            stop = ((z >= zlim) & (e > 0.0)) | ((z <= -zlim) & (e < 0.0))
            stop |= (raw != tau) & (kf * e * (raw - tau) > 0.0)
            e = where(stop, 0.0, e)
        return dd, ddphi, e, tau, diff, total, tan

    def resolve(theta: np.ndarray, omega: np.ndarray, phi: np.ndarray, dphi: np.ndarray,
                z: np.ndarray, fx: np.ndarray, fy: np.ndarray, contact: np.ndarray,
                masks: tuple[np.ndarray, ...] | None, fallen: np.ndarray,
                r1: tuple[Any, ...]) -> tuple[np.ndarray, Any, tuple[Any, ...]]:
        """Per-lane contact resolution from the flat reactions (`resolve_contact`)."""
        eligible = not_bilateral & ~fallen & ((contact == FLAT) | ((phi == 0.0) & (dphi == 0.0)))
        flat_r = r1 if masks is None else stage(theta, omega, phi, dphi, z, fx, fy, None)
        heel0, toe0 = edge_forces(flat_r[4], flat_r[5])
        new = where(heel0 < 0.0, where(heel0 <= toe0, ON_TOE, ON_HEEL),
                    where(toe0 < 0.0, ON_HEEL, FLAT))
        new = where(eligible, new, contact).astype(np.int8)
        if masks is not None or (new != contact).any():
            masks = pivot_masks(new)
            r1 = stage(theta, omega, phi, dphi, z, fx, fy, masks)
        return new, masks, r1

    theta = np.zeros(n)
    omega = np.zeros(n)
    phi = np.zeros(n)
    dphi = np.zeros(n)
    z = np.zeros(n)
    contact = np.full(n, FLAT, dtype=np.int8)
    min_fh = np.full(n, np.inf)
    min_ft = np.full(n, np.inf)
    lost_step = np.full(n, -1)
    fall_step = np.full(n, -1)
    last_out = np.full(n, -1)
    band = SETTLING_FRACTION * np.maximum(np.abs(target - theta), SETTLING_FLOOR_RAD)
    target_ok = np.where(np.isfinite(target), target, 0.0)
    not_bilateral = ~bilateral

    record = record_every is not None
    if record:
        n_rec = steps // record_every + 1
        names = ('theta_rad', 'dtheta_radps', 'tau_nm', 'heel_n', 'toe_n', 'integral',
                 'foot_angle_rad', 'contact')
        series = {name: np.empty((n_rec, n)) for name in names}
        times = []
    shared_loads = all(p is slopes[0] for p in slopes) and all(
        p is pushes_x[0] for p in pushes_x) and all(p is pushes_z[0] for p in pushes_z)

    row = 0
    h = dt_s
    hh = 0.5 * h
    h6 = h / 6.0
    masks = None
    any_fallen = False
    fallen = np.zeros(n, dtype=bool)
    buf_theta = np.empty((_CHUNK_STEPS, n))
    buf_heel = np.empty((_CHUNK_STEPS, n))
    buf_toe = np.empty((_CHUNK_STEPS, n))
    for chunk_start in range(0, steps, _CHUNK_STEPS):
        chunk = np.arange(chunk_start, min(chunk_start + _CHUNK_STEPS, steps))
        t0 = chunk * h
        loads = []
        for t, left in ((t0, False), (t0 + hh, False), (t0 + h, True)):
            if shared_loads:
                alpha = slopes[0].sample(t, left=left)[:, None]
                px = pushes_x[0].sample(t, left=left)[:, None]
                pz = pushes_z[0].sample(t, left=left)[:, None]
            else:
                alpha = _sample_lanes(slopes, t, left)
                px = _sample_lanes(pushes_x, t, left)
                pz = _sample_lanes(pushes_z, t, left)
            weight = mass * grav
            fx_t = weight * np.sin(alpha) + px
            fy_t = weight * (1.0 - np.cos(alpha)) + pz
            if fx_t.shape[1] == 1:
                # Shared loads: one float per step broadcasts cheaper than a stride-0 row.
                loads.append(fx_t[:, 0].tolist())
                loads.append(fy_t[:, 0].tolist())
            else:
                loads.append(fx_t)
                loads.append(fy_t)
        fx0s, fy0s, fxms, fyms, fx1s, fy1s = loads
        m = len(chunk)
        for j, step_n in enumerate(chunk.tolist()):
            fx0, fy0, fxm, fym, fx1, fy1 = fx0s[j], fy0s[j], fxms[j], fyms[j], fx1s[j], fy1s[j]
            r1 = stage(theta, omega, phi, dphi, z, fx0, fy0, masks)
            # Contact resolution at the start of the step (as the scalar stepper does):
            # only needed when a flat reaction is negative or some foot pivots.
            if masks is not None or (r1[5] < np.abs(r1[4])).any():
                contact, masks, r1 = resolve(theta, omega, phi, dphi, z, fx0, fy0, contact,
                                             masks, fallen, r1)
            a1, p1, e1, tau = r1[0], r1[1], r1[2], r1[3]
            heel, toe = edge_forces(r1[4], r1[5])
            if any_fallen:
                tau = where(fallen, 0.0, tau)
                heel = where(fallen, 0.0, heel)
                toe = where(fallen, 0.0, toe)
                buf_heel[j] = where(fallen, np.inf, heel)
                buf_toe[j] = where(fallen, np.inf, toe)
            else:
                buf_heel[j] = heel
                buf_toe[j] = toe
            buf_theta[j] = theta
            if record and step_n % record_every == 0:
                for name, val in (('theta_rad', theta), ('dtheta_radps', omega),
                                  ('tau_nm', tau), ('heel_n', heel), ('toe_n', toe),
                                  ('integral', z), ('foot_angle_rad', phi),
                                  ('contact', contact)):
                    series[name][row] = val
                times.append(step_n * h)
                row += 1

            if masks is not None:
                th2 = theta + hh * omega
                om2 = omega + hh * a1
                ph2 = phi + hh * dphi
                dp2 = dphi + hh * p1
                a2, p2, e2 = stage(th2, om2, ph2, dp2, z + hh * e1, fxm, fym, masks, cop_form)[:3]
                th3 = theta + hh * om2
                om3 = omega + hh * a2
                ph3 = phi + hh * dp2
                dp3 = dphi + hh * p2
                a3, p3, e3 = stage(th3, om3, ph3, dp3, z + hh * e2, fxm, fym, masks, cop_form)[:3]
                th4 = theta + h * om3
                om4 = omega + h * a3
                ph4 = phi + h * dp3
                dp4 = dphi + h * p3
                a4, p4, e4 = stage(th4, om4, ph4, dp4, z + h * e3, fx1, fy1, masks, cop_form)[:3]
            else:
                th2 = theta + hh * omega
                om2 = omega + hh * a1
                a2, _, e2 = stage(th2, om2, phi, dphi, z + hh * e1, fxm, fym, None, cop_form)[:3]
                th3 = theta + hh * om2
                om3 = omega + hh * a2
                a3, _, e3 = stage(th3, om3, phi, dphi, z + hh * e2, fxm, fym, None, cop_form)[:3]
                th4 = theta + h * om3
                om4 = omega + h * a3
                a4, _, e4 = stage(th4, om4, phi, dphi, z + h * e3, fx1, fy1, None, cop_form)[:3]
            new_theta = theta + h6 * (omega + 2.0 * (om2 + om3) + om4)
            new_omega = omega + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            new_z = z + h6 * (e1 + 2.0 * (e2 + e3) + e4)
            if masks is not None:
                new_phi = phi + h6 * (dphi + 2.0 * (dp2 + dp3) + dp4)
                new_dphi = dphi + h6 * (p1 + 2.0 * (p2 + p3) + p4)
                landed = (((contact == ON_TOE) & (new_phi <= 0.0))
                          | ((contact == ON_HEEL) & (new_phi >= 0.0)))
                if landed.any():
                    land_theta = new_theta + new_phi
                    pivot_x = where(contact == ON_HEEL, -half, half)
                    land_omega = landing_omega(sin(land_theta), cos(land_theta), 0.0, 1.0,
                                               new_omega, new_dphi, pivot_x, k)
                    new_theta = where(landed, land_theta, new_theta)
                    new_omega = where(landed, land_omega, new_omega)
                    new_phi = where(landed, 0.0, new_phi)
                    new_dphi = where(landed, 0.0, new_dphi)
                    contact = where(landed, FLAT, contact).astype(np.int8)
                flat_now = contact == FLAT
                new_phi = where(flat_now, 0.0, new_phi)
                new_dphi = where(flat_now, 0.0, new_dphi)
                falls = ~fallen & ((np.abs(new_phi) > fall_foot)
                                   | (np.abs(new_theta + new_phi) > fall_body))
            else:
                new_phi = phi
                new_dphi = dphi
                falls = ~fallen & (np.abs(new_theta) > fall_body)
            if any_fallen:
                new_theta = where(fallen, theta, new_theta)
                new_omega = where(fallen, omega, new_omega)
                new_phi = where(fallen, phi, new_phi)
                new_dphi = where(fallen, dphi, new_dphi)
                new_z = where(fallen, z, new_z)
            if falls.any():
                fall_step = where(falls, step_n + 1, fall_step)
                contact = where(falls, FALLEN, contact).astype(np.int8)
                fallen = fallen | falls
                any_fallen = True
                masks = pivot_masks(contact)
            elif masks is not None:
                masks = pivot_masks(contact)
            theta, omega, phi, dphi, z = new_theta, new_omega, new_phi, new_dphi, new_z
        # Per-chunk summary bookkeeping (vectorised over the chunk's steps).
        hb, tb = buf_heel[:m], buf_toe[:m]
        np.minimum(min_fh, hb.min(axis=0), out=min_fh)
        np.minimum(min_ft, tb.min(axis=0), out=min_ft)
        lost = (hb <= 0.0) | (tb <= 0.0)
        has = lost.any(axis=0)
        if has.any():
            first = chunk_start + np.argmax(lost, axis=0)
            lost_step = where((lost_step < 0) & has, first, lost_step)
        out = np.abs(buf_theta[:m] - target_ok) > band
        has = out.any(axis=0)
        if has.any():
            last = chunk_start + m - 1 - np.argmax(out[::-1], axis=0)
            last_out = where(has, last, last_out)

    # Final sample (end of the run), contact resolved as the single run does.
    fx_end = loads[4][-1]
    fy_end = loads[5][-1]
    r = stage(theta, omega, phi, dphi, z, fx_end, fy_end, masks)
    contact_end, _, r = resolve(theta, omega, phi, dphi, z, fx_end, fy_end, contact, masks,
                                fallen, r)
    tau = r[3]
    heel, toe = edge_forces(r[4], r[5])
    fallen_end = contact_end == FALLEN
    tau = where(fallen_end, 0.0, tau)
    heel = where(fallen_end, 0.0, heel)
    toe = where(fallen_end, 0.0, toe)
    alive = ~fallen_end
    min_fh = where(alive, np.minimum(min_fh, heel), min_fh)
    min_ft = where(alive, np.minimum(min_ft, toe), min_ft)
    lost_step = where(alive & (lost_step < 0) & ((heel <= 0.0) | (toe <= 0.0)), steps,
                      lost_step)
    last_out = where(np.abs(theta - target) > band, steps, last_out)
    if record and steps % record_every == 0:
        for name, val in (('theta_rad', theta), ('dtheta_radps', omega), ('tau_nm', tau),
                          ('heel_n', heel), ('toe_n', toe), ('integral', z),
                          ('foot_angle_rad', phi), ('contact', contact_end)):
            series[name][row] = val
        times.append(steps * h)
        row += 1

    fell = fall_step >= 0
    settled = np.isfinite(target) & ~fell & (last_out < steps)
    settle = where(settled, np.round((last_out + 1) * h, 9), np.nan)
    lost_time = where(lost_step >= 0, np.round(lost_step * h, 9), np.nan)
    arrays = {
        'final_theta': theta.copy(),
        'final_tau': np.asarray(tau, dtype=float),
        'final_fh_minus_ft': np.asarray(heel - toe, dtype=float),
        'min_fh': min_fh,
        'min_ft': min_ft,
        'contact_lost': lost_step >= 0,
        'contact_lost_time': lost_time,
        'settling_time': settle,
    }
    summaries = []
    for i in range(n):
        summary = {}
        for key in SUMMARY_KEYS:
            value = arrays[key][i]
            if key == 'contact_lost':
                summary[key] = bool(value)
            elif key in ('contact_lost_time', 'settling_time'):
                summary[key] = None if math.isnan(value) else float(value)
            else:
                summary[key] = float(value)
        summaries.append(summary)
    result = BatchResult(
        summaries=summaries,
        summary_arrays=arrays,
        stationary_angle_rad=target,
        fell=fell,
        fall_time_s=where(fell, np.round(fall_step * h, 9), np.nan),
    )
    if record:
        result.time_s = np.asarray(times)
        result.series = {name: arr[:row] for name, arr in series.items()}
        result.series['contact'] = result.series['contact'].astype(np.int8)
    return result
