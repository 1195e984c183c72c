"""Many closed-loop runs at once: the same equations on numpy arrays, one lane per parameter set.

`simulate_batch` runs the lanes' RK4 steps in chunks; its parts: the per-lane inputs
(`lane_inputs`), the lanes' vector state and stage (`vector_lanes`), what is kept of them
and the result (`batch_results`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from balance_controller.control_law.laws import BalanceLaw
from balance_controller.simulation.batch_results import (
    VECTOR_CHUNK_STEPS,
    BatchResult,
    ChunkBuffers,
    LaneResults,
)
from balance_controller.simulation.lane_inputs import (
    LaneLoads,
    lane_column,
    lane_count,
    lane_profiles,
)
from balance_controller.simulation.single import (
    CHUNK_STEPS,
    MAX_RECORDED_SAMPLES,
    SETTLING_FLOOR_RAD,
    SETTLING_FRACTION,
    check_timing,
    final_stationary_angle,
    load_samples,
    stepper_for,
)
from balance_controller.simulation.step_size import (
    flat_mode_eigenvalues,
    step_size_message,
    unstable_lanes,
)
from balance_controller.simulation.vector_lanes import VectorLanes
from biped_common.model.dynamics import edge_forces
from biped_common.model.params import PlaneParams
from biped_common.model.stepper import FLAT

__all__ = ['MAX_BATCH_SERIES_VALUES', 'BatchResult', 'simulate_batch']

_PARAM_FIELDS = frozenset(
    f.name for f in dataclasses.fields(PlaneParams) if f.init and f.name != 'bilateral_contact'
)
_LAW_FIELDS = frozenset(f.name for f in dataclasses.fields(BalanceLaw) if f.name != 'kind')
#: At most this many values (samples x lanes) per recorded series (8 series x 8 B: 256 MB).
MAX_BATCH_SERIES_VALUES = 4 * MAX_RECORDED_SAMPLES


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
    n = lane_count(lanes, {'slope': slope, 'push_x': push_x, 'push_z': push_z})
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
    slopes = lane_profiles(slope, 'slope', n)
    pushes_x = lane_profiles(push_x, 'push_x', n)
    pushes_z = lane_profiles(push_z, 'push_z', n)

    end_s = steps * dt_s
    target = np.array([final_stationary_angle(p, lw, s, px, pz, end_s) for p, lw, s, px, pz in
                       zip(lane_params, lane_laws, slopes, pushes_x, pushes_z, strict=True)])
    band = SETTLING_FRACTION * np.maximum(np.abs(target), SETTLING_FLOOR_RAD)
    target_ok = np.where(np.isfinite(target), target, 0.0)
    weight = lane_column([p.body_mass_kg * p.gravity_mps2 for p in lane_params])
    lane_loads = LaneLoads(slopes, pushes_x, pushes_z, weight)

    # Results per lane (filled as lanes finish: handed off, fallen, or at the end).
    out = LaneResults(n, steps, record_every)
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

    vec = VectorLanes(lane_params, lane_laws, law.kind.cop_form)
    _check_lane_step_sizes(vec, lane_loads, target_ok, end_s, dt_s, lane_params, lane_laws)
    handoff_left = max(16, n // 16) if scalar_handoff is None else scalar_handoff
    h = dt_s
    hh = 0.5 * h
    h6 = h / 6.0
    buf = ChunkBuffers(vec.n)
    loads: list[Any] = []
    for chunk_start in range(0, steps, VECTOR_CHUNK_STEPS):
        chunk = list(range(chunk_start, min(chunk_start + VECTOR_CHUNK_STEPS, steps)))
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


def _check_lane_step_sizes(vec: VectorLanes, lane_loads: LaneLoads, theta: np.ndarray,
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
