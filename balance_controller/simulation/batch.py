"""Many closed-loop runs at once: the same equations on numpy arrays, one lane per parameter set."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.simulation.single import (
    CHUNK_STEPS,
    MAX_RECORDED_SAMPLES,
    SETTLING_FLOOR_RAD,
    SETTLING_FRACTION,
    SUMMARY_KEYS,
    check_timing,
    final_stationary_angle,
    is_diverged,
    load_samples,
    stepper_for,
)
from balance_controller.simulation.step_size import (
    flat_mode_eigenvalues,
    step_size_message,
    unstable_lanes,
)
from biped_common.law_kernels import cop_error, force_error, law_torque
from biped_common.model.dynamics import (
    edge_forces,
    flat_constants,
    flat_dynamics,
    landing_omega,
    model_constants,
    pivot_dynamics,
)
from biped_common.model.loads import PiecewiseLinearProfile, as_profile
from biped_common.model.params import PlaneParams
from biped_common.model.stepper import FALLEN, FLAT, ON_HEEL, ON_TOE

_PARAM_FIELDS = frozenset(
    f.name for f in dataclasses.fields(PlaneParams) if f.init and f.name != 'bilateral_contact'
)
_LAW_FIELDS = frozenset(f.name for f in dataclasses.fields(BalanceLaw) if f.name != 'kind')
_CHUNK_STEPS = 100
#: At most this many values (samples x lanes) per recorded series (8 series x 8 B: 256 MB).
MAX_BATCH_SERIES_VALUES = 4 * MAX_RECORDED_SAMPLES


@dataclass
class BatchResult:
    """Per-lane summaries and, optionally, decimated time series of a batch.

    Attributes:
        summaries: one dict per lane with exactly the keys of `SUMMARY_KEYS`.
        summary_arrays: the same as arrays (None -> nan for the time keys).
        stationary_angle_rad: analytic stationary angle per lane for its final load.
        fell: per lane, reached FALLEN (a diverged lane too).
        diverged: per lane, the state became non-finite (the run ended there, as a fall).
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
    diverged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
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


class _LaneLoads:
    """Per-lane body loads, sampled once per distinct (slope, push_x, push_z) triple."""

    def __init__(self, slopes: list[PiecewiseLinearProfile],
                 pushes_x: list[PiecewiseLinearProfile],
                 pushes_z: list[PiecewiseLinearProfile], weight: float | np.ndarray) -> None:
        groups: dict[tuple, int] = {}
        index = np.empty(len(slopes), dtype=np.intp)
        for lane, key in enumerate(zip(slopes, pushes_x, pushes_z, strict=True)):
            index[lane] = groups.setdefault(key, len(groups))
        self.groups = list(groups)
        self.index = index
        self.weight = weight
        #: One group and one weight: the loads are plain floats per step (cheapest).
        self.shared = len(self.groups) == 1 and not isinstance(weight, np.ndarray)

    def sample(self, t: np.ndarray, left: bool, ids: np.ndarray) -> tuple[Any, Any]:
        """(fx, fy) at times t for lanes ids: float lists if shared, else (len(t), len(ids))."""
        weight = self.weight
        if isinstance(weight, np.ndarray):
            weight = weight[ids]
        per_lane_weight = isinstance(weight, np.ndarray)
        fxs, fys = [], []
        for slope, px, pz in self.groups:
            alpha = slope.sample(t, left=left)
            if per_lane_weight:
                fxs.append(np.sin(alpha))
                fys.append(1.0 - np.cos(alpha))
            else:
                fxs.append(weight * np.sin(alpha) + px.sample(t, left=left))
                fys.append(weight * (1.0 - np.cos(alpha)) + pz.sample(t, left=left))
        if self.shared:
            return fxs[0].tolist(), fys[0].tolist()
        idx = self.index[ids]
        # np.take keeps the result C-ordered: each step reads one contiguous row (fancy
        # indexing [:, idx] would give a column-major array and strided rows).
        fx = np.take(np.stack(fxs, axis=1), idx, axis=1)
        fy = np.take(np.stack(fys, axis=1), idx, axis=1)
        if per_lane_weight:
            px = np.take(np.stack([g[1].sample(t, left=left) for g in self.groups], axis=1),
                         idx, axis=1)
            pz = np.take(np.stack([g[2].sample(t, left=left) for g in self.groups], axis=1),
                         idx, axis=1)
            fx = weight * fx + px
            fy = weight * fy + pz
        return fx, fy


@np.errstate(over='ignore', invalid='ignore')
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
    scalar_handoff: int | None = None,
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
        scalar_handoff: at most this many lanes whose foot leaves FLAT are finished by the
            scalar stepper (the same equations, run from the state where the contact
            switched; cheaper than the masked vector pivot path for a few lanes); the others
            switch contact in the vector path with per-lane masks. None = max(16, n // 16);
            0 = always masks.

    Returns:
        A `BatchResult`.

    Raises:
        ValueError: bad lane values or parameters, naming the lane and the reason; dt_s
            too large for RK4 in some lane (`balance_controller.simulation.step_size`).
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
    if scalar_handoff is not None and (not isinstance(scalar_handoff, int)
                                       or scalar_handoff < 0):
        msg = f'scalar_handoff must be None or an int >= 0, got {scalar_handoff!r}'
        raise ValueError(msg)
    n = _lane_count(lanes, {'slope': slope, 'push_x': push_x, 'push_z': push_z})
    if record_every is not None and (steps // record_every + 1) * n > MAX_BATCH_SERIES_VALUES:
        msg = (f'record_every {record_every} keeps {steps // record_every + 1} samples x {n} '
               f'lanes of duration_s {duration_s:g} s at dt_s {dt_s:g} s, above the cap of '
               f'{MAX_BATCH_SERIES_VALUES} values per series; record less often (record_every '
               f'>= {-(-(steps + 1) * n // MAX_BATCH_SERIES_VALUES)}) or fewer lanes')
        raise ValueError(msg)
    handoff_left = max(16, n // 16) if scalar_handoff is None else scalar_handoff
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

    end_s = steps * dt_s
    target = np.array([final_stationary_angle(p, lw, s, px, pz, end_s) for p, lw, s, px, pz in
                       zip(lane_params, lane_laws, slopes, pushes_x, pushes_z, strict=True)])
    band = SETTLING_FRACTION * np.maximum(np.abs(target), SETTLING_FLOOR_RAD)
    target_ok = np.where(np.isfinite(target), target, 0.0)
    weight = _column([p.body_mass_kg * p.gravity_mps2 for p in lane_params])
    lane_loads = _LaneLoads(slopes, pushes_x, pushes_z, weight)

    # Results per lane (filled as lanes finish: handed off, fallen, or at the end).
    out = _Results(n, steps, record_every)
    out.band, out.target = band, target_ok

    def hand_off(i: int, step_n: int, state: tuple[float, ...]) -> None:
        """Finish lane i with the scalar stepper from the start of step step_n."""
        stepper, b0 = stepper_for(lane_params[i], lane_laws[i])
        final = (*state, FLAT)
        # In chunks of CHUNK_STEPS steps, as `simulate`: bounded memory on long runs.
        for start in range(step_n, steps, CHUNK_STEPS):
            count = min(CHUNK_STEPS, steps - start)
            loads = load_samples(lane_params[i].body_mass_kg, lane_params[i].gravity_mps2,
                                 slopes[i], pushes_x[i], pushes_z[i], count, dt_s, start=start)
            final, rows = stepper.run(*final, dt_s, *loads, b0)
            if start + count == steps:
                end = stepper.evaluate(*final, loads[4][-1], loads[5][-1], b0)
                rows.append((final[0], final[1], final[2], final[4], end[0], end[1], end[2],
                             end[3], end[4]))
            out.finish_rows(i, start, np.array(rows, dtype=float))

    vec = _VectorLanes(lane_params, lane_laws, law.kind.cop_form)
    _check_lane_step_sizes(vec, lane_loads, target_ok, end_s, dt_s, lane_params, lane_laws)
    handoff_left = max(16, n // 16) if scalar_handoff is None else scalar_handoff
    h = dt_s
    hh = 0.5 * h
    h6 = h / 6.0
    buf = _Buffers(vec.n)
    loads: list[Any] = []
    for chunk_start in range(0, steps, _CHUNK_STEPS):
        chunk = list(range(chunk_start, min(chunk_start + _CHUNK_STEPS, steps)))
        t0 = np.asarray(chunk, dtype=float) * h
        loads = []
        for t, left in ((t0, False), (t0 + hh, False), (t0 + h, True)):
            loads.extend(lane_loads.sample(t, left, vec.ids))
        buf.start(chunk_start, vec.n)
        for j, step_n in enumerate(chunk):
            if vec.n == 0:
                break
            fx0, fy0, fxm, fym, fx1, fy1 = (a[j] for a in loads)
            r1 = vec.stage(vec.theta, vec.omega, vec.phi, vec.dphi, vec.z, fx0, fy0)
            # Contact resolution at the start of the step (as the scalar stepper does):
            # only needed when a flat reaction is negative or some foot pivots.
            if vec.masks is not None or (r1[5] < np.abs(r1[4])).any():
                r1 = vec.resolve(fx0, fy0, r1)
                switched = np.flatnonzero((vec.contact != FLAT) & (vec.phi == 0.0)
                                          & (vec.dphi == 0.0))[:handoff_left]
                if switched.size:
                    out.flush(buf, vec.ids, j)
                    for i in switched.tolist():
                        hand_off(int(vec.ids[i]), step_n,
                                 (vec.theta[i], vec.omega[i], 0.0, 0.0, vec.z[i]))
                    handoff_left -= switched.size
                    keep = np.ones(vec.n, dtype=bool)
                    keep[switched] = False
                    loads = vec.compact(keep, loads)
                    buf.compact(keep)
                    if vec.n == 0:
                        break
                    fx0, fy0, fxm, fym, fx1, fy1 = (a[j] for a in loads)
                    r1 = tuple(x[keep] if isinstance(x, np.ndarray) else x for x in r1)
            a1, p1, e1, tau = r1[0], r1[1], r1[2], r1[3]
            heel, toe = edge_forces(r1[4], r1[5])
            buf.put(j, vec.theta, heel, toe)
            if out.record and step_n % record_every == 0:
                out.record_row(step_n, vec.ids, (vec.theta, vec.omega, vec.phi, vec.z,
                                                 vec.contact, tau, heel, toe))
            theta, omega, phi, dphi, z = vec.theta, vec.omega, vec.phi, vec.dphi, vec.z
            stage = vec.stage
            if vec.masks is not None:
                th2 = theta + hh * omega
                om2 = omega + hh * a1
                ph2 = phi + hh * dphi
                dp2 = dphi + hh * p1
                a2, p2, e2 = stage(th2, om2, ph2, dp2, z + hh * e1, fxm, fym, False)[:3]
                th3 = theta + hh * om2
                om3 = omega + hh * a2
                ph3 = phi + hh * dp2
                dp3 = dphi + hh * p2
                a3, p3, e3 = stage(th3, om3, ph3, dp3, z + hh * e2, fxm, fym, False)[:3]
                th4 = theta + h * om3
                om4 = omega + h * a3
                ph4 = phi + h * dp3
                dp4 = dphi + h * p3
                a4, p4, e4 = stage(th4, om4, ph4, dp4, z + h * e3, fx1, fy1, False)[:3]
            else:
                th2 = theta + hh * omega
                om2 = omega + hh * a1
                a2, _, e2 = stage(th2, om2, phi, dphi, z + hh * e1, fxm, fym, False)[:3]
                th3 = theta + hh * om2
                om3 = omega + hh * a2
                a3, _, e3 = stage(th3, om3, phi, dphi, z + hh * e2, fxm, fym, False)[:3]
                th4 = theta + h * om3
                om4 = omega + h * a3
                a4, _, e4 = stage(th4, om4, phi, dphi, z + h * e3, fx1, fy1, False)[:3]
            vec.theta = theta + h6 * (omega + 2.0 * (om2 + om3) + om4)
            vec.omega = omega + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            vec.z = z + h6 * (e1 + 2.0 * (e2 + e3) + e4)
            if vec.masks is not None:
                vec.phi = phi + h6 * (dphi + 2.0 * (dp2 + dp3) + dp4)
                vec.dphi = dphi + h6 * (p1 + 2.0 * (p2 + p3) + p4)
                vec.land()
                # ~(x <= limit): a NaN state falls too (it is reported as diverged).
                falls = ~((np.abs(vec.phi) <= vec.fall_foot)
                          & (np.abs(vec.theta + vec.phi) <= vec.fall_body))
            else:
                falls = ~(np.abs(vec.theta) <= vec.fall_body)
            if falls.any():
                # Fallen lanes are frozen: finish them now and drop them from the vector.
                out.flush(buf, vec.ids, j + 1)
                idx = np.flatnonzero(falls)
                for i in idx.tolist():
                    out.finish_fallen(int(vec.ids[i]), step_n + 1, (
                        vec.theta[i], vec.omega[i], vec.phi[i], vec.z[i]))
                keep = ~falls
                loads = vec.compact(keep, loads)
                buf.compact(keep)
                vec.masks = vec.pivot_masks()
            elif vec.masks is not None:
                vec.masks = vec.pivot_masks()
        out.flush(buf, vec.ids, len(chunk))

    # Final sample (end of the run), contact resolved as the single run does.
    if vec.n:
        fx_end = loads[4][-1]
        fy_end = loads[5][-1]
        r = vec.stage(vec.theta, vec.omega, vec.phi, vec.dphi, vec.z, fx_end, fy_end)
        r = vec.resolve(fx_end, fy_end, r)
        heel, toe = edge_forces(r[4], r[5])
        out.finish_active(vec.ids, steps, (vec.theta, vec.omega, vec.phi, vec.z, vec.contact,
                                           r[3], heel, toe))
    return out.result(h, target)


def _check_lane_step_sizes(vec: _VectorLanes, lane_loads: _LaneLoads, theta: np.ndarray,
                           end_s: float, dt_s: float, lane_params: list[PlaneParams],
                           lane_laws: list[BalanceLaw]) -> None:
    """Refuse the batch if dt_s is too large for RK4 in some lane (as `simulate` does)."""
    fx, fy = lane_loads.sample(np.array([end_s]), True, vec.ids)
    fx = fx[0] if isinstance(fx, list) else np.asarray(fx)[0]
    fy = fy[0] if isinstance(fy, list) else np.asarray(fy)[0]
    eig = flat_mode_eigenvalues(vec.k, vec.coeffs, vec.cop_form, vec.fd, vec.pd, theta, fx, fy)
    bad = np.flatnonzero(unstable_lanes(eig, dt_s))
    if bad.size:
        i = int(bad[0])
        reason = step_size_message(eig[i], dt_s, lane_params[i].body_inertia_kgm2,
                                   lane_laws[i].kd)
        msg = f'lane {i} (and {bad.size - 1} more): {reason}' if bad.size > 1 else (
            f'lane {i}: {reason}')
        raise ValueError(msg)


class _VectorLanes:
    """The active lanes' state and constants as arrays (a float where lanes share it)."""

    def __init__(self, lane_params: list[PlaneParams], lane_laws: list[BalanceLaw],
                 cop_form: bool) -> None:
        n = len(lane_params)
        self.n = n
        self.ids = np.arange(n)
        self.k = tuple(_column(col) for col in zip(*(model_constants(p) for p in lane_params),
                                                   strict=True))
        self.coeffs = tuple(_column(col) for col in zip(
            *(law_coefficients(lw, p) for lw, p in zip(lane_laws, lane_params, strict=True)),
            strict=True))
        self.cop_form = cop_form
        self.fd = _column([lw.fd_n for lw in lane_laws])
        self.pd = _column([lw.pd_m for lw in lane_laws])
        self.sat = _column([lw.torque_limit_nm if lw.torque_limit_nm is not None else np.inf
                            for lw in lane_laws])
        self.zlim = _column([lw.integral_limit if lw.integral_limit is not None else np.inf
                             for lw in lane_laws])
        self.use_sat = bool(np.isfinite(self.sat).any())
        self.windup = self.use_sat or bool(np.isfinite(self.zlim).any())
        self.not_bilateral = ~np.array([p.bilateral_contact for p in lane_params])
        self.fall_foot = _column([p.fall_foot_angle_rad for p in lane_params])
        self.fall_body = _column([p.fall_body_angle_rad for p in lane_params])
        self.theta = np.zeros(n)
        self.omega = np.zeros(n)
        self.phi = np.zeros(n)
        self.dphi = np.zeros(n)
        self.z = np.zeros(n)
        self.contact = np.full(n, FLAT, dtype=np.int8)
        self.masks: tuple[Any, ...] | None = None
        self._derive()

    def _derive(self) -> None:
        self.kflat = flat_constants(self.k)
        self.half = self.k[4]
        self.kf = self.coeffs[3]
        self.fd_zero = isinstance(self.fd, float) and self.fd == 0.0
        # Flat lanes have |theta| <= fall_body_angle_rad at every step start (fallen lanes
        # leave the vector); with that limit well below pi/2, cos(theta) > 0 in every stage.
        self.cos_from_sin = bool(np.all(np.asarray(self.fall_body) < 1.45))

    def compact(self, keep: np.ndarray, loads: list[Any]) -> list[Any]:
        """Drop the lanes where keep is False; return the loads for the kept lanes."""
        def cut(x: Any) -> Any:
            return x[keep] if isinstance(x, np.ndarray) else x
        self.ids = self.ids[keep]
        self.n = int(self.ids.size)
        self.k = tuple(cut(x) for x in self.k)
        self.coeffs = tuple(cut(x) for x in self.coeffs)
        for name in ('fd', 'pd', 'sat', 'zlim', 'not_bilateral', 'fall_foot', 'fall_body',
                     'theta', 'omega', 'phi', 'dphi', 'z', 'contact'):
            setattr(self, name, cut(getattr(self, name)))
        self._derive()
        self.masks = self.pivot_masks()
        return [x[:, keep] if isinstance(x, np.ndarray) else x for x in loads]

    def pivot_masks(self, contact: np.ndarray | None = None) -> tuple[np.ndarray, ...] | None:
        """(on_toe, on_heel, pivot, pivot_x) for the contact states, None if all flat."""
        contact = self.contact if contact is None else contact
        on_toe = contact == ON_TOE
        on_heel = contact == ON_HEEL
        pivot = on_toe | on_heel
        if not pivot.any():
            return None
        return on_toe, on_heel, pivot, np.where(on_heel, -self.half, self.half)

    def stage(self, theta: np.ndarray, omega: np.ndarray, phi: np.ndarray, dphi: np.ndarray,
              z: np.ndarray, fx: Any, fy: Any, reactions: bool = True,
              masks: Any = False) -> tuple[Any, ...]:
        """(theta'', phi'', integrand, tau, F_H - F_T, F_H + F_T, tangential) per lane.

        With reactions=False (force form, flat lanes) the last two may be None.
        """
        masks = self.masks if masks is False else masks
        s = np.sin(theta)
        # All lanes flat and |theta| below the fall limit (< pi/2): cos >= 0, and
        # sqrt(1 - s^2) is cheaper than a second transcendental.
        c = np.sqrt(1.0 - s * s) if masks is None and self.cos_from_sin else np.cos(theta)
        tau = law_torque(s, c, theta, omega, z, self.coeffs)
        raw = tau
        if self.use_sat:
            tau = np.clip(tau, -self.sat, self.sat)
        dd, diff, total, tan = flat_dynamics(s, c, omega, tau, fx, fy, self.kflat,
                                             reactions or self.cop_form or masks is not None)
        ddphi = 0.0
        if masks is not None:
            on_toe, _on_heel, pivot, pivot_x = masks
            ddp, ddphi_p, normal, tanp = pivot_dynamics(
                s, c, np.sin(phi), np.cos(phi), omega, dphi, tau, fx, fy, pivot_x, self.k)
            dd = np.where(pivot, ddp, dd)
            ddphi = np.where(pivot, ddphi_p, 0.0)
            diff = np.where(pivot, np.where(on_toe, -normal, normal), diff)
            total = np.where(pivot, normal, total)
            tan = np.where(pivot, tanp, tan)
        if self.cop_form:
            e = cop_error(diff, total, self.half, self.pd)
        elif self.fd_zero:
            e = diff                                # force_error(diff, 0.0)
        else:
            e = force_error(diff, self.fd)
        if self.windup:
            stop = ((z >= self.zlim) & (e > 0.0)) | ((z <= -self.zlim) & (e < 0.0))
            stop |= (raw != tau) & (self.kf * e * (raw - tau) > 0.0)
            e = np.where(stop, 0.0, e)
        return dd, ddphi, e, tau, diff, total, tan

    def resolve(self, fx: Any, fy: Any, r1: tuple[Any, ...]) -> tuple[Any, ...]:
        """Per-lane contact resolution from the flat reactions (`resolve_contact`)."""
        contact = self.contact
        eligible = self.not_bilateral & ((contact == FLAT)
                                         | ((self.phi == 0.0) & (self.dphi == 0.0)))
        flat_r = r1 if self.masks is None else self.stage(
            self.theta, self.omega, self.phi, self.dphi, self.z, fx, fy, masks=None)
        heel0, toe0 = edge_forces(flat_r[4], flat_r[5])
        new = np.where(heel0 < 0.0, np.where(heel0 <= toe0, ON_TOE, ON_HEEL),
                       np.where(toe0 < 0.0, ON_HEEL, FLAT))
        new = np.where(eligible, new, contact).astype(np.int8)
        if self.masks is not None or (new != contact).any():
            self.contact = new
            self.masks = self.pivot_masks()
            r1 = self.stage(self.theta, self.omega, self.phi, self.dphi, self.z, fx, fy)
        return r1

    def land(self) -> None:
        """Inelastic landing of the lanes whose foot angle came back through 0."""
        contact = self.contact
        landed = (((contact == ON_TOE) & (self.phi <= 0.0))
                  | ((contact == ON_HEEL) & (self.phi >= 0.0)))
        if landed.any():
            land_theta = self.theta + self.phi
            pivot_x = np.where(contact == ON_HEEL, -self.half, self.half)
            land_omega = landing_omega(np.sin(land_theta), np.cos(land_theta), 0.0, 1.0,
                                       self.omega, self.dphi, pivot_x, self.k)
            self.theta = np.where(landed, land_theta, self.theta)
            self.omega = np.where(landed, land_omega, self.omega)
            self.contact = np.where(landed, FLAT, contact).astype(np.int8)
        flat_now = self.contact == FLAT
        self.phi = np.where(flat_now, 0.0, self.phi)
        self.dphi = np.where(flat_now, 0.0, self.dphi)


class _Buffers:
    """Per-chunk samples of theta, F_H, F_T of the active lanes (for the summaries)."""

    def __init__(self, n: int) -> None:
        self.theta = np.empty((_CHUNK_STEPS, n))
        self.heel = np.empty((_CHUNK_STEPS, n))
        self.toe = np.empty((_CHUNK_STEPS, n))
        self.first_step = 0
        self.flushed = 0

    def start(self, first_step: int, n: int) -> None:
        """Begin a chunk whose row 0 is step first_step."""
        if self.theta.shape[1] != n:
            self.__init__(n)
        self.first_step = first_step
        self.flushed = 0

    def put(self, j: int, theta: np.ndarray, heel: np.ndarray, toe: np.ndarray) -> None:
        """Store the samples of row j."""
        self.theta[j] = theta
        self.heel[j] = heel
        self.toe[j] = toe

    def compact(self, keep: np.ndarray) -> None:
        """Drop lanes (their rows were flushed)."""
        self.theta = self.theta[:, keep]
        self.heel = self.heel[:, keep]
        self.toe = self.toe[:, keep]


class _Results:
    """Per-lane summary quantities and series, merged as lanes finish."""

    def __init__(self, n: int, steps: int, record_every: int | None) -> None:
        self.n = n
        self.steps = steps
        self.min_fh = np.full(n, np.inf)
        self.min_ft = np.full(n, np.inf)
        self.lost_step = np.full(n, -1)
        self.last_out = np.full(n, -1)
        self.fall_step = np.full(n, -1)
        self.diverged = np.zeros(n, dtype=bool)
        self.final = np.zeros((n, 4))        # theta, tau, heel, toe at the end
        self.band = np.zeros(n)
        self.target = np.zeros(n)
        self.record = record_every is not None
        self.every = record_every or 1
        self.names = ('theta_rad', 'dtheta_radps', 'foot_angle_rad', 'integral', 'contact',
                      'tau_nm', 'heel_n', 'toe_n')
        if self.record:
            n_rec = steps // self.every + 1
            self.series = {name: np.zeros((n_rec, n)) for name in self.names}

    def flush(self, buf: _Buffers, ids: np.ndarray, upto: int) -> None:
        """Fold buffer rows [flushed, upto) of the active lanes ids into the summaries."""
        lo = buf.flushed
        if upto <= lo or ids.size == 0:
            buf.flushed = max(buf.flushed, upto)
            return
        hb, tb, th = buf.heel[lo:upto], buf.toe[lo:upto], buf.theta[lo:upto]
        self.min_fh[ids] = np.minimum(self.min_fh[ids], hb.min(axis=0))
        self.min_ft[ids] = np.minimum(self.min_ft[ids], tb.min(axis=0))
        lost = np.minimum(hb, tb) <= 0.0
        has = lost.any(axis=0)
        if has.any():
            first = buf.first_step + lo + np.argmax(lost, axis=0)
            cur = self.lost_step[ids]
            self.lost_step[ids] = np.where((cur < 0) & has, first, cur)
        outside = ~(np.abs(th - self.target[ids]) <= self.band[ids])   # NaN is outside
        has = outside.any(axis=0)
        if has.any():
            last = buf.first_step + upto - 1 - np.argmax(outside[::-1], axis=0)
            self.last_out[ids] = np.where(has, last, self.last_out[ids])
        buf.flushed = upto

    def record_row(self, step_n: int, ids: np.ndarray, values: tuple[Any, ...]) -> None:
        """Store one recorded sample (theta, omega, phi, z, contact, tau, heel, toe)."""
        r = step_n // self.every
        for name, val in zip(self.names, values, strict=True):
            self.series[name][r, ids] = val

    def finish_rows(self, i: int, start: int, rec: np.ndarray) -> None:
        """Lane i, scalar path: rows for steps start.. (a chunk; the last one ends the run)."""
        contact = rec[:, 4].astype(np.int8)
        alive = contact != FALLEN
        heel, toe = rec[:, 6], rec[:, 7]
        if alive.any():
            self.min_fh[i] = min(self.min_fh[i], heel[alive].min())
            self.min_ft[i] = min(self.min_ft[i], toe[alive].min())
        lost = np.flatnonzero(alive & ((heel <= 0.0) | (toe <= 0.0)))
        if lost.size and self.lost_step[i] < 0:
            self.lost_step[i] = start + lost[0]
        outside = np.flatnonzero(~(np.abs(rec[:, 0] - self.target[i]) <= self.band[i]))
        if outside.size:
            self.last_out[i] = start + outside[-1]
        fallen = np.flatnonzero(~alive)
        if fallen.size:
            if self.fall_step[i] < 0:
                self.fall_step[i] = start + fallen[0]
            # rec columns: theta, omega, phi, z (the foot rate is not recorded: 0 here).
            self.diverged[i] = is_diverged(rec[-1, 0], rec[-1, 1], rec[-1, 2], 0.0, rec[-1, 3])
        self.final[i] = (rec[-1, 0], rec[-1, 5], rec[-1, 6], rec[-1, 7])
        if self.record:
            first = -(-start // self.every) * self.every   # first recorded step >= start
            idx = np.arange(first, start + len(rec), self.every)
            for col, name in enumerate(self.names):
                self.series[name][idx // self.every, i] = rec[idx - start, col]

    def finish_fallen(self, i: int, fall_step: int, frozen: tuple[float, ...]) -> None:
        """Lane i fell during step fall_step - 1; its state stays frozen to the end."""
        self.fall_step[i] = fall_step
        theta, omega, phi, z = frozen
        self.final[i] = (theta, 0.0, 0.0, 0.0)
        self.diverged[i] = is_diverged(theta, omega, phi, 0.0, z)
        if not abs(theta - self.target[i]) <= self.band[i]:
            self.last_out[i] = self.steps
        if self.record:
            first = -(-fall_step // self.every)            # first recorded row after
            rows = np.arange(first, self.steps // self.every + 1)
            for name, val in zip(self.names, (theta, omega, phi, z, FALLEN, 0.0, 0.0, 0.0),
                                 strict=True):
                self.series[name][rows, i] = val

    def finish_active(self, ids: np.ndarray, steps: int, values: tuple[Any, ...]) -> None:
        """The lanes still in the vector at the end: their final sample."""
        theta, _omega, _phi, _z, _contact, tau, heel, toe = values
        self.final[ids] = np.stack([theta, tau, heel, toe], axis=1)
        self.min_fh[ids] = np.minimum(self.min_fh[ids], heel)
        self.min_ft[ids] = np.minimum(self.min_ft[ids], toe)
        lost = (heel <= 0.0) | (toe <= 0.0)
        cur = self.lost_step[ids]
        self.lost_step[ids] = np.where(lost & (cur < 0), steps, cur)
        outside = ~(np.abs(theta - self.target[ids]) <= self.band[ids])
        self.last_out[ids] = np.where(outside, steps, self.last_out[ids])
        if self.record and steps % self.every == 0:
            self.record_row(steps, ids, values)

    def result(self, h: float, target: np.ndarray) -> BatchResult:
        """Assemble the BatchResult."""
        fell = self.fall_step >= 0
        settled = np.isfinite(target) & ~fell & (self.last_out < self.steps)
        # A fall is a contact loss (at the latest at the fall instant), as in `simulate`.
        lost_step = np.where(fell & ((self.lost_step < 0) | (self.fall_step < self.lost_step)),
                             self.fall_step, self.lost_step)
        fall_time = np.where(fell, np.round(self.fall_step * h, 9), np.nan)
        arrays = {
            'final_theta': self.final[:, 0].copy(),
            'final_tau': self.final[:, 1].copy(),
            'final_fh_minus_ft': self.final[:, 2] - self.final[:, 3],
            'min_fh': self.min_fh,
            'min_ft': self.min_ft,
            'contact_lost': lost_step >= 0,
            'contact_lost_time': np.where(lost_step >= 0, np.round(lost_step * h, 9), np.nan),
            'settling_time': np.where(settled, np.round((self.last_out + 1) * h, 9), np.nan),
            'fell': fell,
            'fall_time': fall_time,
            'diverged': self.diverged & fell,
        }
        summaries = []
        for i in range(self.n):
            summary: dict[str, Any] = {}
            for key in SUMMARY_KEYS:
                value = arrays[key][i]
                if key in ('contact_lost', 'fell', 'diverged'):
                    summary[key] = bool(value)
                elif key in ('contact_lost_time', 'settling_time', 'fall_time'):
                    summary[key] = None if math.isnan(value) else float(value)
                else:
                    summary[key] = float(value)
            summaries.append(summary)
        result = BatchResult(
            summaries=summaries,
            summary_arrays=arrays,
            stationary_angle_rad=target,
            fell=fell,
            fall_time_s=fall_time,
            diverged=arrays['diverged'].copy(),
        )
        if self.record:
            n_rec = self.steps // self.every + 1
            result.time_s = np.arange(n_rec) * (self.every * h)
            result.series = dict(self.series)
            result.series['contact'] = result.series['contact'].astype(np.int8)
        return result
