"""Scalar RK4 stepper of the closed loop (plant + law + integral), shared by plant and simulator.

One step holds the contact state fixed: it is resolved at the start of the step (a flat
foot whose heel or toe reaction would go negative starts to rotate about the other edge),
the five states (theta, dtheta, foot angle, its rate, the law's integral) are advanced by
classic RK4, then a landing (foot angle back through 0) or a fall is applied.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from biped_common.law_kernels import cop_error, force_error
from biped_common.model.dynamics import (
    edge_forces,
    flat_constants,
    landing_omega,
    pivot_dynamics,
)
from biped_common.model.params import Contact

FLAT = int(Contact.FLAT)
ON_HEEL = int(Contact.ON_HEEL)
ON_TOE = int(Contact.ON_TOE)
FALLEN = int(Contact.FALLEN)

#: (theta, omega, phi, dphi, integral, contact): the state a step ends in.
StepState = tuple[float, float, float, float, float, int]
_F = float
#: step(theta, omega, phi, dphi, z, contact, h, fx0, fy0, fxm, fym, fx1, fy1, b0).
StepFn = Callable[[_F, _F, _F, _F, _F, int, _F, _F, _F, _F, _F, _F, _F, _F], 'StepResult']
#: evaluate(theta, omega, phi, dphi, z, contact, fx, fy, b0) -> (contact, tau, heel, toe, ...).
EvaluateFn = Callable[[_F, _F, _F, _F, _F, int, _F, _F, _F],
                      tuple[int, float, float, float, float, float]]
#: run(theta, omega, phi, dphi, z, contact, h, fx0s, fy0s, fxms, fyms, fx1s, fy1s, b0).
RunFn = Callable[[_F, _F, _F, _F, _F, int, _F, list[float], list[float], list[float],
                  list[float], list[float], list[float], _F],
                 tuple[StepState, list[tuple[float, ...]]]]
#: advance(theta, omega, phi, dphi, z, contact, h, fx0, fy0, fxm, fym, fx1, fy1, b0).
AdvanceFn = Callable[[_F, _F, _F, _F, _F, int, _F, _F, _F, _F, _F, _F, _F, _F], StepState]


class ScalarStepper(NamedTuple):
    """The functions `make_scalar_stepper` returns (see there)."""

    step: StepFn
    evaluate: EvaluateFn
    run: RunFn
    advance: AdvanceFn


#: (theta, dtheta, phi, dphi, integral, contact, tau, heel, toe, tangential): the state after
#: the step and the torque and reactions at its start.
StepResult = tuple[float, float, float, float, float, int, float, float, float, float]


def resolve_contact(contact: int, phi: float, dphi: float, heel: float, toe: float,
                    bilateral: bool) -> int:
    """Contact state for a step given the flat-foot reactions at its start.

    A flat foot (or a pivoting foot that has not yet lifted, phi = dphi = 0) keeps both
    edges while both reactions are >= 0; otherwise it pivots about the edge that still
    pushes (heel < 0: ON_TOE; toe < 0: ON_HEEL). Bilateral contacts never lift.
    """
    if bilateral or contact == FALLEN:
        return contact
    if contact != FLAT and (phi != 0.0 or dphi != 0.0):
        return contact
    if heel < 0.0 and heel <= toe:
        return ON_TOE
    if toe < 0.0:
        return ON_HEEL
    return FLAT


def make_scalar_stepper(
    k: tuple[float, ...],
    coeffs: tuple[float, ...],
    *,
    cop_form: bool = False,
    fd_n: float = 0.0,
    pd_m: float = 0.0,
    torque_limit_nm: float | None = None,
    integral_limit: float | None = None,
    bilateral: bool = False,
    fall_foot_angle_rad: float = 0.5,
    fall_body_angle_rad: float = 1.2,
) -> ScalarStepper:
    """Build the RK4 step function of the closed loop for one parameter set (floats only).

    Args:
        k: model constants (`biped_common.model.dynamics.model_constants`).
        coeffs: law constants (`law_coefficients`); their first entry b0 is replaced by the
            ``b0`` argument of each call (the plant passes its torque there).
        cop_form: integrate the CoP error (law 20) instead of the force error.
        fd_n: F_d of law (19), N.
        pd_m: P_d of law (20), m.
        torque_limit_nm: torque saturation, or None.
        integral_limit: anti-windup bound of the integral, or None.
        bilateral: edges never lift.
        fall_foot_angle_rad: |foot angle| that means FALLEN.
        fall_body_angle_rad: |theta + foot angle| that means FALLEN (a non-finite angle
            also ends the run as FALLEN: divergence never runs on as NaN).

    Returns:
        A `ScalarStepper` ``(step, evaluate, run)``:
        ``step(theta, omega, phi, dphi, z, contact, h, fx0, fy0, fxm, fym, fx1, fy1, b0)``
        -> `StepResult`, where (fx0, fy0), (fxm, fym), (fx1, fy1) are the body loads at the
        start, the middle and the end of the step;
        ``evaluate(theta, omega, phi, dphi, z, contact, fx, fy, b0)`` -> ``(contact, tau,
        heel, toe, tangential, integrand)`` at that state, contact resolved, no advance;
        ``run(theta, omega, phi, dphi, z, contact, h, fx0s, fy0s, fxms, fyms, fx1s, fy1s,
        b0)`` -> ``(final_state, rows)``: many steps (one per entry of the load lists),
        ``final_state = (theta, omega, phi, dphi, z, contact)`` and one row per step
        ``(theta, omega, phi, z, contact, tau, heel, toe, tangential)`` at its start;
        ``advance(theta, omega, phi, dphi, z, contact, h, fx0, fy0, fxm, fym, fx1, fy1, b0)``
        -> ``final_state``: one step of ``run`` (it calls ``run`` with one-entry lists and
        drops the row: one step body, not a copy), the plant's per-cycle path.
    """
    half_length = k[4]
    kflat = flat_constants(k)
    sin = math.sin
    cos = math.cos
    sat = torque_limit_nm
    zlim = integral_limit
    windup = sat is not None or zlim is not None
    kf = coeffs[3]
    simple = not windup and not cop_form
    fd_zero = fd_n == 0.0

    # The law's and the flat foot's constants, unpacked once: `stage` below is
    # `law_torque` and `flat_dynamics` written out (the same expressions, so the same
    # floats), the plant's innermost call (10 per mock cycle).
    _, kd, kp, _, gs, gc = coeffs
    length, h_ankle, ml, mg_body, mg_foot, inv_i, inv_l = kflat

    def stage(theta: float, omega: float, phi: float, dphi: float, z: float, fx: float,
              fy: float, contact: int, b0: float) -> tuple[float, ...]:
        # -> (theta'', phi'', integrand, tau, F_H - F_T, F_H + F_T, tangential)
        s = sin(theta)
        c = cos(theta)
        tau = b0 - kd * omega - kp * theta + kf * z - gs * s + gc * c  # law_torque
        raw = tau
        if sat is not None:
            tau = sat if tau > sat else (-sat if tau < -sat else tau)
        if contact == FLAT:
            # flat_dynamics(s, c, omega, tau, fx, fy, kflat): eqs. (3)-(5) with h
            dd = ((mg_body - fy) * length * s + fx * length * c + tau) * inv_i
            w2 = omega * omega
            tan = ml * (dd * c - w2 * s) - fx
            total = mg_foot + (mg_body - ml * (dd * s + w2 * c) - fy)
            diff = (tau + h_ankle * tan) * inv_l
            if simple:
                # force_error(diff, F_d) with F_d = 0 is diff itself.
                e = diff if fd_zero else force_error(diff, fd_n)
                return dd, 0.0, e, tau, diff, total, tan
            ddphi = 0.0
        else:
            pivot_x = half_length if contact == ON_TOE else -half_length
            dd, ddphi, total, tan = pivot_dynamics(
                s, c, sin(phi), cos(phi), omega, dphi, tau, fx, fy, pivot_x, k)
            diff = -total if contact == ON_TOE else total
        e = cop_error(diff, total, half_length, pd_m) if cop_form else force_error(diff, fd_n)
        if windup:
            if zlim is not None and ((z >= zlim and e > 0.0) or (z <= -zlim and e < 0.0)):
                e = 0.0
            if raw != tau and kf * e * (raw - tau) > 0.0:
                e = 0.0
        return dd, ddphi, e, tau, diff, total, tan

    def start(theta: float, omega: float, phi: float, dphi: float, z: float, contact: int,
              fx: float, fy: float, b0: float) -> tuple[int, tuple[float, ...]]:
        r1 = stage(theta, omega, phi, dphi, z, fx, fy, contact, b0)
        if contact == FLAT and r1[5] >= abs(r1[4]):
            return contact, r1
        if not bilateral and (contact == FLAT or (phi == 0.0 and dphi == 0.0)):
            if contact != FLAT:
                contact = FLAT
                r1 = stage(theta, omega, phi, dphi, z, fx, fy, contact, b0)
            heel, toe = edge_forces(r1[4], r1[5])
            new = resolve_contact(contact, phi, dphi, heel, toe, bilateral)
            if new != contact:
                contact = new
                r1 = stage(theta, omega, phi, dphi, z, fx, fy, contact, b0)
        return contact, r1

    def evaluate(theta: float, omega: float, phi: float, dphi: float, z: float, contact: int,
                 fx: float, fy: float, b0: float) -> tuple[int, float, float, float, float,
                                                          float]:
        if contact == FALLEN:
            return contact, 0.0, 0.0, 0.0, 0.0, 0.0
        contact, r = start(theta, omega, phi, dphi, z, contact, fx, fy, b0)
        diff, total = r[4], r[5]  # edge_forces(diff, total), written out
        return contact, r[3], 0.5 * (total + diff), 0.5 * (total - diff), r[6], r[2]

    def run(theta: float, omega: float, phi: float, dphi: float, z: float, contact: int,
            h: float, fx0s: list[float], fy0s: list[float], fxms: list[float],
            fyms: list[float], fx1s: list[float], fy1s: list[float], b0: float
            ) -> tuple[tuple[float, float, float, float, float, int], list[tuple]]:
        hh = 0.5 * h
        h6 = h / 6.0
        rows: list[tuple] = []
        append = rows.append
        for fx0, fy0, fxm, fym, fx1, fy1 in zip(fx0s, fy0s, fxms, fyms, fx1s, fy1s,
                                                strict=True):
            if contact == FALLEN:
                append((theta, omega, phi, z, contact, 0.0, 0.0, 0.0, 0.0))
                continue
            r1 = stage(theta, omega, phi, dphi, z, fx0, fy0, contact, b0)
            if contact != FLAT or r1[5] < abs(r1[4]):
                contact, r1 = start(theta, omega, phi, dphi, z, contact, fx0, fy0, b0)
            a1, p1, e1, tau1, diff1, total1, tan1 = r1
            # edge_forces(diff1, total1), written out
            append((theta, omega, phi, z, contact, tau1, 0.5 * (total1 + diff1),
                    0.5 * (total1 - diff1), tan1))
            try:
                th2 = theta + hh * omega
                om2 = omega + hh * a1
                ph2 = phi + hh * dphi
                dp2 = dphi + hh * p1
                a2, p2, e2, _, _, _, _ = stage(th2, om2, ph2, dp2, z + hh * e1, fxm, fym,
                                               contact, b0)
                th3 = theta + hh * om2
                om3 = omega + hh * a2
                ph3 = phi + hh * dp2
                dp3 = dphi + hh * p2
                a3, p3, e3, _, _, _, _ = stage(th3, om3, ph3, dp3, z + hh * e2, fxm, fym,
                                               contact, b0)
                th4 = theta + h * om3
                om4 = omega + h * a3
                ph4 = phi + h * dp3
                dp4 = dphi + h * p3
                a4, p4, e4, _, _, _, _ = stage(th4, om4, ph4, dp4, z + h * e3, fx1, fy1,
                                               contact, b0)
                theta = theta + h6 * (omega + 2.0 * (om2 + om3) + om4)
                omega = omega + h6 * (a1 + 2.0 * (a2 + a3) + a4)
                z = z + h6 * (e1 + 2.0 * (e2 + e3) + e4)
                if contact != FLAT:
                    phi = phi + h6 * (dphi + 2.0 * (dp2 + dp3) + dp4)
                    dphi = dphi + h6 * (p1 + 2.0 * (p2 + p3) + p4)
                    if ((contact == ON_TOE and phi <= 0.0)
                            or (contact == ON_HEEL and phi >= 0.0)):
                        # Inelastic landing back to flat; the body keeps its absolute angle.
                        theta += phi
                        pivot_x = half_length if contact == ON_TOE else -half_length
                        omega = landing_omega(sin(theta), cos(theta), 0.0, 1.0, omega, dphi,
                                              pivot_x, k)
                        phi = 0.0
                        dphi = 0.0
                        contact = FLAT
                # Written so that NaN falls too: a non-finite state (theta and phi carry
                # any NaN or inf of the step) ends the run like a fall (the simulator
                # reports it as diverged).
                if not (abs(phi) <= fall_foot_angle_rad
                        and abs(theta + phi) <= fall_body_angle_rad):
                    contact = FALLEN
            except (ValueError, OverflowError):
                # math.sin/cos of an infinite stage value: the state diverged within the
                # step (its row at the start is already recorded); end the run as for NaN.
                theta = omega = phi = dphi = z = math.nan
                contact = FALLEN
        return (theta, omega, phi, dphi, z, contact), rows

    def advance(theta: float, omega: float, phi: float, dphi: float, z: float, contact: int,
                h: float, fx0: float, fy0: float, fxm: float, fym: float, fx1: float,
                fy1: float, b0: float) -> tuple[float, float, float, float, float, int]:
        # One step of `run` (the same code: its step body is not copied), row dropped.
        return run(theta, omega, phi, dphi, z, contact, h, [fx0], [fy0], [fxm], [fym],
                   [fx1], [fy1], b0)[0]

    def step(theta: float, omega: float, phi: float, dphi: float, z: float, contact: int,
             h: float, fx0: float, fy0: float, fxm: float, fym: float, fx1: float,
             fy1: float, b0: float) -> StepResult:
        state, rows = run(theta, omega, phi, dphi, z, contact, h, [fx0], [fy0], [fxm],
                          [fym], [fx1], [fy1], b0)
        row = rows[0]
        return (*state, row[5], row[6], row[7], row[8])

    return ScalarStepper(step, evaluate, run, advance)
