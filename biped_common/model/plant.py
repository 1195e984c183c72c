"""PlanePlant: the body-on-foot model advanced one RK4 step at a time with a held torque."""

from __future__ import annotations

import math

from biped_common.law_kernels import constant_torque_coefficients
from biped_common.model.dynamics import model_constants, slope_load
from biped_common.model.params import Contact, ContactForces, PlaneParams, PlaneState
from biped_common.model.stepper import make_scalar_stepper

_CONTACTS = tuple(Contact)


class PlanePlant:
    """The planar robot of the paper's Fig. 2 with unilateral heel/toe contacts.

    ``step`` holds the torque over the step (zero-order hold, as a digital controller
    does) and advances the model by one RK4 step; the contact state switches between
    steps (see `biped_common.model.stepper`).

    Args:
        params: model parameters.
        state: initial state; None = upright, flat, at rest.
    """

    def __init__(self, params: PlaneParams, state: PlaneState | None = None) -> None:
        if not isinstance(params, PlaneParams):
            msg = f'params must be a PlaneParams, got {type(params).__name__}'
            raise ValueError(msg)
        self.params = params
        self._k = model_constants(params)
        stepper = make_scalar_stepper(
            self._k,
            constant_torque_coefficients(0.0),
            bilateral=params.bilateral_contact,
            fall_foot_angle_rad=params.fall_foot_angle_rad,
            fall_body_angle_rad=params.fall_body_angle_rad,
        )
        self._step = stepper.step
        self._evaluate = stepper.evaluate
        self._advance = stepper.advance
        self._mass = params.body_mass_kg
        self._g = params.gravity_mps2
        self._state_cache: PlaneState | None = None
        self.reset(state)

    def reset(self, state: PlaneState | None = None) -> None:
        """Set the state (None = upright, flat, at rest)."""
        if state is None:
            state = PlaneState(0.0, 0.0)
        if not isinstance(state, PlaneState):
            msg = f'state must be a PlaneState, got {type(state).__name__}'
            raise ValueError(msg)
        self._x = (state.theta_rad, state.dtheta_radps, state.foot_angle_rad,
                   state.dfoot_angle_radps)
        self._contact = int(state.contact)
        self._state_cache = state

    @property
    def state(self) -> PlaneState:
        """The current state."""
        if self._state_cache is None:
            theta, omega, phi, dphi = self._x
            self._state_cache = PlaneState._unchecked(theta, omega, phi, dphi,
                                                     _CONTACTS[self._contact])
        return self._state_cache

    @property
    def theta_rad(self) -> float:
        """The current ankle angle theta (cheaper than ``state.theta_rad``)."""
        return self._x[0]

    @property
    def dtheta_radps(self) -> float:
        """The current ankle rate (cheaper than ``state.dtheta_radps``)."""
        return self._x[1]

    @property
    def contact(self) -> Contact:
        """The current contact state (cheaper than ``state.contact``)."""
        return _CONTACTS[self._contact]

    def step(
        self,
        torque_nm: float,
        dt_s: float,
        ground_tilt_rad: float = 0.0,
        push_x_n: float = 0.0,
        push_z_n: float = 0.0,
    ) -> ContactForces:
        """Advance one RK4 step with the torque held.

        Args:
            torque_nm: ankle torque on the body (eq. 3 sign: > 0 raises theta and F_H), N·m.
            dt_s: step, s (> 0, <= 0.1).
            ground_tilt_rad: slope alpha of eq. (21), rad.
            push_x_n: extra force on the body CoM along the sole toward the toe, N.
            push_z_n: extra force on the body CoM normal to the sole, up, N.

        Returns:
            The ground reactions at the end of the step (the lifted edge reads 0; all 0
            once FALLEN).

        Raises:
            ValueError: non-finite input or dt_s out of range.
        """
        e = self.step_reactions(torque_nm, dt_s, ground_tilt_rad, push_x_n, push_z_n)
        return ContactForces(e[0], e[1], e[2])

    def step_reactions(
        self,
        torque_nm: float,
        dt_s: float,
        ground_tilt_rad: float = 0.0,
        push_x_n: float = 0.0,
        push_z_n: float = 0.0,
    ) -> tuple[float, float, float]:
        """`step` returning the reactions as a plain (heel_n, toe_n, tangential_n) tuple.

        The same step (same checks, same numbers) without building a ContactForces, for
        callers that step every cycle and read the edges only (the mock hardware).

        Raises:
            ValueError: non-finite input or dt_s out of range.
        """
        if not (math.isfinite(torque_nm) and math.isfinite(ground_tilt_rad)
                and math.isfinite(push_x_n) and math.isfinite(push_z_n)):
            msg = (f'non-finite plant input: torque_nm={torque_nm}, ground_tilt_rad='
                   f'{ground_tilt_rad}, push_x_n={push_x_n}, push_z_n={push_z_n}')
            raise ValueError(msg)
        if not (0.0 < dt_s <= 0.1):
            msg = f'dt_s must be in (0, 0.1] s, got {dt_s}'
            raise ValueError(msg)
        weight = self._mass * self._g
        fx = weight * math.sin(ground_tilt_rad) + push_x_n
        fy = weight * (1.0 - math.cos(ground_tilt_rad)) + push_z_n
        theta, omega, phi, dphi = self._x
        # One step of the stepper's `run` (what its `step` wraps, without lists or rows).
        theta, omega, phi, dphi, _, contact = self._advance(
            theta, omega, phi, dphi, 0.0, self._contact, dt_s, fx, fy, fx, fy, fx, fy,
            torque_nm)
        # Reactions at the end of the step (the contact is resolved there, for this torque).
        e = self._evaluate(theta, omega, phi, dphi, 0.0, contact, fx, fy, torque_nm)
        self._x = (theta, omega, phi, dphi)
        self._contact = e[0]
        self._state_cache = None
        return e[2], e[3], e[4]

    def forces(self, torque_nm: float, ground_tilt_rad: float = 0.0, push_x_n: float = 0.0,
               push_z_n: float = 0.0) -> ContactForces:
        """Reactions at the current state for a torque, without advancing (contact as now)."""
        fx, fy = slope_load(math.sin, math.cos, self._mass, self._g, ground_tilt_rad)
        fx += push_x_n
        fy += push_z_n
        theta, omega, phi, dphi = self._x
        e = self._evaluate(theta, omega, phi, dphi, 0.0, self._contact, fx, fy, torque_nm)
        return ContactForces(e[2], e[3], e[4])
