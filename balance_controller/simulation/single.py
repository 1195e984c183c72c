"""One closed-loop run: the model under a balance law, RK4 with the law's integral as a state."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.simulation.step_size import check_step_size
from biped_common.model.dynamics import model_constants, stationary_angle_rad
from biped_common.model.loads import PiecewiseLinearProfile, as_profile
from biped_common.model.params import Contact, PlaneParams, PlaneState
from biped_common.model.stepper import FALLEN, ScalarStepper, make_scalar_stepper

#: The keys of every run summary, in order.
SUMMARY_KEYS = (
    'final_theta',
    'final_tau',
    'final_fh_minus_ft',
    'min_fh',
    'min_ft',
    'contact_lost',
    'contact_lost_time',
    'settling_time',
    'fell',
    'fall_time',
    'diverged',
)

#: Settling band: 2 % of the step from the initial to the stationary angle, at least
#: ``SETTLING_FLOOR_RAD`` * 2 % wide (so a run that starts at its stationary angle has a band).
SETTLING_FRACTION = 0.02
SETTLING_FLOOR_RAD = 0.01

#: At most this many steps per run (3600 s at the paper's 1 ms): beyond it a run takes
#: hours; refused with the duration, dt and the cap.
MAX_STEPS = 3_600_000
#: At most this many recorded samples per series (9 series x 8 B each: 72 MB); with
#: ``record_every=None`` the decimation is chosen to stay below it.
MAX_RECORDED_SAMPLES = 1_000_000
#: Steps the scalar run integrates per chunk (bounds the per-step rows held at once).
CHUNK_STEPS = 65_536

ProfileLike = float | PiecewiseLinearProfile | Any

#: A run that ends FALLEN with a non-finite state, or with |theta + foot angle| or |foot
#: angle| beyond this, diverged: a real fall crosses the fall limit (1.2 rad) by a few
#: omega * dt, only a numerical blow-up jumps past pi rad in one step.
DIVERGED_ANGLE_RAD = math.pi


def is_diverged(theta: float, omega: float, phi: float, dphi: float, z: float) -> bool:
    """True if the state a FALLEN run froze at is a divergence (see DIVERGED_ANGLE_RAD)."""
    if not all(math.isfinite(v) for v in (theta, omega, phi, dphi, z)):
        return True
    return abs(theta + phi) > DIVERGED_ANGLE_RAD or abs(phi) > DIVERGED_ANGLE_RAD


@dataclass
class SimulationResult:
    """Time series and summary of one run (samples every ``record_every`` steps).

    Attributes:
        time_s: sample times, s.
        theta_rad: ankle angle theta.
        dtheta_radps: its rate.
        tau_nm: law torque (after saturation, if any).
        heel_n: F_H (0 while lifted).
        toe_n: F_T.
        integral: the law's integral state tau_f (N·s or m·s).
        foot_angle_rad: foot angle about its pivot edge.
        contact: Contact values (int8).
        summary: dict with exactly `SUMMARY_KEYS` (a fall counts as a contact loss:
            contact_lost is True and contact_lost_time at the latest fall_time).
        stationary_angle_rad: the analytic stationary angle for the final load.
        fell: the run reached FALLEN (a diverged run too).
        fall_time_s: when, or None.
        diverged: the state became non-finite (NaN or inf) or jumped past
            `DIVERGED_ANGLE_RAD` in one step; the run ended there as FALLEN (fell is True)
            and never settles (final values nan, or the blown-up angle).
    """

    time_s: np.ndarray
    theta_rad: np.ndarray
    dtheta_radps: np.ndarray
    tau_nm: np.ndarray
    heel_n: np.ndarray
    toe_n: np.ndarray
    integral: np.ndarray
    foot_angle_rad: np.ndarray
    contact: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)
    stationary_angle_rad: float = 0.0
    fell: bool = False
    fall_time_s: float | None = None
    diverged: bool = False


def stepper_for(params: PlaneParams, law: BalanceLaw) -> tuple[ScalarStepper, float]:
    """The scalar closed-loop stepper of a parameter set and law, and its b0 argument."""
    coeffs = law_coefficients(law, params)
    stepper = make_scalar_stepper(
        model_constants(params), coeffs, cop_form=law.kind.cop_form, fd_n=law.fd_n,
        pd_m=law.pd_m, torque_limit_nm=law.torque_limit_nm, integral_limit=law.integral_limit,
        bilateral=params.bilateral_contact, fall_foot_angle_rad=params.fall_foot_angle_rad,
        fall_body_angle_rad=params.fall_body_angle_rad)
    return stepper, coeffs[0]


def check_timing(duration_s: float, dt_s: float) -> int:
    """Validate the run length and step; return the number of steps."""
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 0.1):
        msg = f'dt_s must be in (0, 0.1] s, got {dt_s}'
        raise ValueError(msg)
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and 0.0 < duration_s <= 3600.0):
        msg = f'duration_s must be in (0, 3600] s, got {duration_s}'
        raise ValueError(msg)
    ratio = duration_s / dt_s
    if not ratio <= MAX_STEPS + 0.5:        # also inf for a subnormal dt
        msg = (f'duration_s {duration_s:g} s at dt_s {dt_s:g} s is {ratio:.3g} steps, above '
               f'the cap of {MAX_STEPS} steps; use a larger dt_s or a shorter duration_s')
        raise ValueError(msg)
    steps = round(ratio)
    if steps < 1:
        msg = f'duration_s {duration_s} is shorter than one step of {dt_s}'
        raise ValueError(msg)
    return steps


def load_samples(
    params_mass_kg: float, g: float, slope: PiecewiseLinearProfile,
    push_x: PiecewiseLinearProfile, push_z: PiecewiseLinearProfile, steps: int, dt_s: float,
    start: int = 0,
) -> tuple[list[float], ...]:
    """Body loads (fx, fy) at the start, middle and end (left limit) of every step, as lists.

    The steps are ``start .. start + steps - 1`` (a chunk of a longer run).
    """
    weight = params_mass_kg * g
    profiles = (slope, push_x, push_z)
    if all(len(set(p.values)) == 1 for p in profiles):
        alpha = slope.values[0]
        fx = [weight * math.sin(alpha) + push_x.values[0]] * steps
        fy = [weight * (1.0 - math.cos(alpha)) + push_z.values[0]] * steps
        return fx, fy, fx, fy, fx, fy
    t0 = np.arange(start, start + steps) * dt_s
    out: list[list[float]] = []
    for t, left in ((t0, False), (t0 + 0.5 * dt_s, False), (t0 + dt_s, True)):
        alpha = slope.sample(t, left=left)
        fx = weight * np.sin(alpha) + push_x.sample(t, left=left)
        fy = weight * (1.0 - np.cos(alpha)) + push_z.sample(t, left=left)
        out.extend((fx.tolist(), fy.tolist()))
    return tuple(out)


def target_fh_minus_ft(law: BalanceLaw, params: PlaneParams, fy_n: float) -> float:
    """The F_H - F_T the law's integral settles to: F_d, or -P_d (F_H + F_T) / l (law 20)."""
    if law.kind.cop_form:
        total = params.total_weight_n - fy_n
        return -law.pd_m * total / params.foot_half_length_m
    return law.fd_n


def final_stationary_angle(params: PlaneParams, law: BalanceLaw, slope: Any, push_x: Any,
                           push_z: Any, end_s: float) -> float:
    """Analytic stationary angle for the loads at the end of the run (nan if none)."""
    alpha = slope(end_s)
    px = push_x(end_s)
    pz = push_z(end_s)
    fy = params.body_mass_kg * params.gravity_mps2 * (1.0 - math.cos(alpha)) + pz
    try:
        return stationary_angle_rad(params, alpha, px, pz, target_fh_minus_ft(law, params, fy))
    except ValueError:
        return math.nan


def settling_time(time_s: np.ndarray, theta: np.ndarray, target: float,
                  fraction: float = SETTLING_FRACTION) -> float | None:
    """First sample time after which theta stays within a band around target (None if not).

    The band is ``|theta - target| <= fraction * max(|target - theta(0)|, 0.01 rad)``; the
    run summaries use fraction = 0.02 on every step (this helper works on a recorded series).
    """
    if not math.isfinite(target):
        return None
    band = fraction * max(abs(target - float(theta[0])), SETTLING_FLOOR_RAD)
    outside = ~(np.abs(theta - target) <= band)         # NaN is never inside the band
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return float(time_s[0])
    return float(time_s[min(idx[-1] + 1, len(time_s) - 1)])


def simulate(
    params: PlaneParams | None = None,
    law: BalanceLaw | None = None,
    *,
    slope: ProfileLike = 0.0,
    push_x: ProfileLike = 0.0,
    push_z: ProfileLike = 0.0,
    duration_s: float = 15.0,
    dt_s: float = 0.001,
    initial_state: PlaneState | None = None,
    initial_integral: float = 0.0,
    record_every: int | None = 1,
) -> SimulationResult:
    """Simulate the closed loop of the paper's Sec. 3 (RK4, 1 ms by default).

    The law's torque is evaluated at every RK4 stage and its integral tau_f is an ODE
    state, as in the paper's simulator. The contact switches between steps.

    Args:
        params: model parameters (default PlaneParams()).
        law: balance law (default law (2) with Table 1 gains).
        slope: slope angle alpha of eq. (21), rad: a constant (applied from t = 0), a
            `PiecewiseLinearProfile` or (time_s, value) pairs.
        push_x: extra force on the body CoM along +x, N (same forms).
        push_z: extra force on the body CoM along +z, N (same forms).
        duration_s: run length, s.
        dt_s: RK4 step, s.
        initial_state: initial state (default upright, flat, at rest).
        initial_integral: initial tau_f.
        record_every: keep one sample in this many steps (the summary uses every step);
            None: 1, or the smallest decimation that keeps at most `MAX_RECORDED_SAMPLES`
            samples. An int that keeps more than that is refused.

    Returns:
        A `SimulationResult`.

    Raises:
        ValueError: bad parameter, with the reason; dt_s too large for RK4 on the loop's
            fastest damped mode (`balance_controller.simulation.step_size`).
    """
    params = PlaneParams() if params is None else params
    law = BalanceLaw() if law is None else law
    if not isinstance(params, PlaneParams):
        msg = f'params must be a PlaneParams, got {type(params).__name__}'
        raise ValueError(msg)
    if not isinstance(law, BalanceLaw):
        msg = f'law must be a BalanceLaw, got {type(law).__name__}'
        raise ValueError(msg)
    steps = check_timing(duration_s, dt_s)
    if record_every is not None and (not isinstance(record_every, int) or record_every < 1):
        msg = f'record_every must be an int >= 1 (or None: automatic), got {record_every!r}'
        raise ValueError(msg)
    if not math.isfinite(initial_integral):
        msg = f'initial_integral must be finite, got {initial_integral}'
        raise ValueError(msg)
    slope_p = as_profile(slope, 'slope')
    push_x_p = as_profile(push_x, 'push_x')
    push_z_p = as_profile(push_z, 'push_z')
    state = PlaneState(0.0, 0.0) if initial_state is None else initial_state
    if not isinstance(state, PlaneState):
        msg = f'initial_state must be a PlaneState, got {type(state).__name__}'
        raise ValueError(msg)

    stepper, b0 = stepper_for(params, law)
    end_s = steps * dt_s
    target = final_stationary_angle(params, law, slope_p, push_x_p, push_z_p, end_s)
    end_load = load_samples(params.body_mass_kg, params.gravity_mps2, slope_p, push_x_p,
                            push_z_p, 1, dt_s, start=steps - 1)
    check_step_size(params, law, dt_s, target if math.isfinite(target) else state.theta_rad,
                    end_load[4][0], end_load[5][0])
    if record_every is None:
        record_every = max(1, -(-(steps + 1) // MAX_RECORDED_SAMPLES))
    elif steps // record_every + 1 > MAX_RECORDED_SAMPLES:
        msg = (f'record_every {record_every} keeps {steps // record_every + 1} samples of '
               f'duration_s {duration_s} s at dt_s {dt_s} s, above the cap of '
               f'{MAX_RECORDED_SAMPLES}; use record_every >= '
               f'{-(-(steps + 1) // MAX_RECORDED_SAMPLES)} or None (chosen automatically)')
        raise ValueError(msg)
    band = SETTLING_FRACTION * max(abs(target - state.theta_rad), SETTLING_FLOOR_RAD)
    # The run goes in chunks of CHUNK_STEPS steps: the summary folds every step in, only
    # the recorded samples are kept, so memory is bounded whatever the run length.
    run_state = (state.theta_rad, state.dtheta_radps, state.foot_angle_rad,
                 state.dfoot_angle_radps, float(initial_integral), int(state.contact))
    min_fh = min_ft = math.inf
    first_lost = first_fallen = last_outside = -1
    kept: list[np.ndarray] = []
    for start in range(0, steps, CHUNK_STEPS):
        count = min(CHUNK_STEPS, steps - start)
        loads = load_samples(params.body_mass_kg, params.gravity_mps2, slope_p, push_x_p,
                             push_z_p, count, dt_s, start=start)
        run_state, rows = stepper.run(*run_state, dt_s, *loads, b0)
        if start + count == steps:
            theta, omega, phi, dphi, z, contact = run_state
            end_contact, tau, heel, toe, tan, _e = stepper.evaluate(
                theta, omega, phi, dphi, z, contact, loads[4][-1], loads[5][-1], b0)
            # One row per step start, plus the end of the run.
            rows.append((theta, omega, phi, z, end_contact, tau, heel, toe, tan))
        rec = np.fromiter(itertools.chain.from_iterable(rows), float, count=9 * len(rows))
        rec = rec.reshape(len(rows), 9)
        alive = rec[:, 4] != FALLEN
        if alive.any():
            min_fh = min(min_fh, float(rec[alive, 6].min()))
            min_ft = min(min_ft, float(rec[alive, 7].min()))
        # Rows of FALLEN steps carry zero forces; the first FALLEN row is the fall instant.
        # A fall is a contact loss too (at the latest at the fall instant): the rows after
        # it are not looked at for F_H, F_T, but the loss must not be hidden.
        if first_lost < 0:
            lost = np.flatnonzero((alive & ((rec[:, 6] <= 0.0) | (rec[:, 7] <= 0.0))) | ~alive)
            first_lost = start + int(lost[0]) if lost.size else -1
        if first_fallen < 0 and not alive.all():
            first_fallen = start + int(np.argmin(alive))
        outside = np.flatnonzero(~(np.abs(rec[:, 0] - target) <= band))   # NaN is outside
        if outside.size:
            last_outside = start + int(outside[-1])
        # A copy when decimating: a strided view would keep the whole chunk alive.
        kept.append(rec if record_every == 1 else rec[-start % record_every::record_every].copy())
        del rows
    rec = np.concatenate(kept)
    kept.clear()
    contacts = rec[:, 4].astype(np.int8)
    time_s = np.arange(0, steps + 1, record_every) * dt_s
    min_fh = min_fh if math.isfinite(min_fh) else math.nan
    min_ft = min_ft if math.isfinite(min_ft) else math.nan
    fell = first_fallen >= 0
    fall_time = round(first_fallen * dt_s, 9) if fell else None
    # A non-finite state ends the run as FALLEN (the stepper's NaN-safe fall test); that,
    # or a jump past pi rad, is a divergence, not a fall of the robot: flagged as such.
    diverged = fell and is_diverged(theta, omega, phi, dphi, z)
    settle = None
    if math.isfinite(target) and not fell:
        if last_outside < 0:
            settle = 0.0
        elif last_outside < steps:
            settle = round((last_outside + 1) * dt_s, 9)
    keep = slice(None)
    result = SimulationResult(
        time_s=time_s[keep].copy(),
        theta_rad=rec[keep, 0].copy(),
        dtheta_radps=rec[keep, 1].copy(),
        tau_nm=rec[keep, 5].copy(),
        heel_n=rec[keep, 6].copy(),
        toe_n=rec[keep, 7].copy(),
        integral=rec[keep, 3].copy(),
        foot_angle_rad=rec[keep, 2].copy(),
        contact=contacts[keep].copy(),
        stationary_angle_rad=target,
        fell=fell,
        fall_time_s=fall_time,
        diverged=diverged,
    )
    result.summary = {
        'final_theta': float(theta),
        'final_tau': float(tau),
        'final_fh_minus_ft': float(heel - toe),
        'min_fh': min_fh,
        'min_ft': min_ft,
        'contact_lost': first_lost >= 0,
        'contact_lost_time': round(first_lost * dt_s, 9) if first_lost >= 0 else None,
        'settling_time': settle,
        'fell': fell,
        'fall_time': fall_time,
        'diverged': diverged,
    }
    return result


__all__ = ['DIVERGED_ANGLE_RAD', 'SUMMARY_KEYS', 'Contact', 'SimulationResult', 'is_diverged',
           'settling_time', 'simulate']
