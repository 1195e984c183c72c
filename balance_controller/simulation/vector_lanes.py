"""The active lanes of a batch as numpy arrays: their state, one RK4 stage, contact, landing.

The same equations as the scalar stepper (`biped_common.model`), one lane per array entry;
a constant all lanes share is a plain float (cheaper to broadcast).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from balance_controller.control_law.laws import BalanceLaw, law_coefficients
from balance_controller.simulation.lane_inputs import lane_column
from biped_common.law_kernels import cop_error, force_error, law_torque
from biped_common.model.dynamics import (
    edge_forces,
    flat_constants,
    flat_dynamics,
    landing_omega,
    model_constants,
    pivot_dynamics,
)
from biped_common.model.params import PlaneParams
from biped_common.model.stepper import FLAT, ON_HEEL, ON_TOE


class VectorLanes:
    """The active lanes' state and constants as arrays (a float where lanes share it)."""

    def __init__(self, lane_params: list[PlaneParams], lane_laws: list[BalanceLaw],
                 cop_form: bool) -> None:
        n = len(lane_params)
        self.n = n
        self.ids = np.arange(n)
        self.k = tuple(lane_column(col) for col in zip(*(model_constants(p) for p in lane_params),
                                                   strict=True))
        self.coeffs = tuple(lane_column(col) for col in zip(
            *(law_coefficients(lw, p) for lw, p in zip(lane_laws, lane_params, strict=True)),
            strict=True))
        self.cop_form = cop_form
        self.fd = lane_column([lw.fd_n for lw in lane_laws])
        self.pd = lane_column([lw.pd_m for lw in lane_laws])
        self.sat = lane_column([lw.torque_limit_nm if lw.torque_limit_nm is not None else np.inf
                            for lw in lane_laws])
        self.zlim = lane_column([lw.integral_limit if lw.integral_limit is not None else np.inf
                             for lw in lane_laws])
        self.use_sat = bool(np.isfinite(self.sat).any())
        self.windup = self.use_sat or bool(np.isfinite(self.zlim).any())
        self.not_bilateral = ~np.array([p.bilateral_contact for p in lane_params])
        self.fall_foot = lane_column([p.fall_foot_angle_rad for p in lane_params])
        self.fall_body = lane_column([p.fall_body_angle_rad for p in lane_params])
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
