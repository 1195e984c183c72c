"""Parameters and state of the planar robot model of the paper's Fig. 2 (body on a foot)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from biped_common.validation import check_finite, check_non_negative, check_positive

#: Default body inertia about the ankle, kg·m² (see docs/api-balance-core.md, "Defaults").
DEFAULT_BODY_INERTIA_KGM2 = 0.15
#: Default foot mass, kg: 4.12 kg (the robot of Sec. 4.1) minus the 4 kg body of Table 1.
DEFAULT_FOOT_MASS_KG = 0.12


class Contact(enum.IntEnum):
    """Contact state of the foot with the ground."""

    #: Both edges on the ground, foot still: eqs. (3)-(5) hold.
    FLAT = 0
    #: Toe lifted, the foot rotates about the heel edge (x = -l); foot angle < 0.
    ON_HEEL = 1
    #: Heel lifted, the foot rotates about the toe edge (x = +l); foot angle > 0.
    ON_TOE = 2
    #: Foot or body angle passed its limit: the robot has fallen, the state is frozen.
    FALLEN = 3


@dataclass(frozen=True)
class PlaneParams:
    """Physical parameters of the planar model (paper Fig. 2, Table 1), validated.

    The body (mass M, CoM at L from the ankle, inertia I about the ankle) stands on a
    symmetric foot (mass m, half-length l, ankle above the sole centre at height h).

    Attributes:
        body_mass_kg: M, kg (Table 1: 4).
        com_distance_m: L, ankle to body CoM, m (Table 1: 0.15).
        body_inertia_kgm2: I, body inertia about the ankle axis, kg·m²; must be at least
            M L² (a point mass). Default 0.15 (why: docs/api-balance-core.md).
        foot_mass_kg: m, kg. Default 0.12 (robot 4.12 kg minus the 4 kg body).
        foot_half_length_m: l, ankle to heel or toe edge, m (Table 1: 0.06).
        ankle_height_m: h, ankle axis above the sole, m (paper model 0; robot 0.065).
        gravity_mps2: g, m/s².
        foot_com_height_m: height of the foot CoM above the sole (on the ankle vertical), m;
            only matters while the foot rotates about an edge.
        foot_inertia_kgm2: foot inertia about its own CoM, kg·m²; None means a uniform
            plate, m (2 l)² / 12. Only matters while the foot rotates.
        bilateral_contact: if True the edges never lift (reactions may go negative), as the
            paper's simulator apparently did; if False (default) contacts are unilateral.
        fall_foot_angle_rad: |foot angle| beyond which the state becomes FALLEN.
        fall_body_angle_rad: |body angle to the ground normal| (theta + foot angle) beyond
            which the state becomes FALLEN.
    """

    body_mass_kg: float = 4.0
    com_distance_m: float = 0.15
    body_inertia_kgm2: float = DEFAULT_BODY_INERTIA_KGM2
    foot_mass_kg: float = DEFAULT_FOOT_MASS_KG
    foot_half_length_m: float = 0.06
    ankle_height_m: float = 0.0
    gravity_mps2: float = 9.81
    foot_com_height_m: float = 0.0
    foot_inertia_kgm2: float | None = None
    bilateral_contact: bool = False
    fall_foot_angle_rad: float = 0.5
    fall_body_angle_rad: float = 1.2
    _foot_inertia: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the first bad one."""
        check_positive('body_mass_kg', self.body_mass_kg)
        check_positive('com_distance_m', self.com_distance_m)
        inertia = check_positive('body_inertia_kgm2', self.body_inertia_kgm2)
        check_non_negative('foot_mass_kg', self.foot_mass_kg)
        half = check_positive('foot_half_length_m', self.foot_half_length_m)
        check_non_negative('ankle_height_m', self.ankle_height_m)
        check_positive('gravity_mps2', self.gravity_mps2)
        check_non_negative('foot_com_height_m', self.foot_com_height_m)
        point_mass = self.body_mass_kg * self.com_distance_m**2
        if inertia < point_mass * (1.0 - 1e-12):
            msg = (
                f'body_inertia_kgm2 = {inertia} is below M L^2 = {point_mass:.6g} '
                '(the inertia about the ankle of a point mass at the CoM)'
            )
            raise ValueError(msg)
        if self.foot_inertia_kgm2 is None:
            foot_inertia = self.foot_mass_kg * (2.0 * half) ** 2 / 12.0
        else:
            foot_inertia = check_non_negative('foot_inertia_kgm2', self.foot_inertia_kgm2)
        object.__setattr__(self, '_foot_inertia', foot_inertia)
        if not isinstance(self.bilateral_contact, bool):
            msg = f'bilateral_contact must be a bool, got {self.bilateral_contact!r}'
            raise ValueError(msg)
        fall_foot = check_positive('fall_foot_angle_rad', self.fall_foot_angle_rad)
        fall_body = check_positive('fall_body_angle_rad', self.fall_body_angle_rad)
        if fall_foot >= math.pi / 2 or fall_body >= math.pi / 2:
            msg = 'fall_foot_angle_rad and fall_body_angle_rad must be < pi/2'
            raise ValueError(msg)

    @property
    def foot_inertia_about_com_kgm2(self) -> float:
        """Foot inertia about its own CoM actually used (default resolved), kg·m²."""
        return self._foot_inertia

    @property
    def gravity_moment_nm(self) -> float:
        """M g L, the gravity compensation amplitude of law (2), N·m."""
        return self.body_mass_kg * self.gravity_mps2 * self.com_distance_m

    @property
    def total_weight_n(self) -> float:
        """(M + m) g, the total normal force at rest on flat ground, N."""
        return (self.body_mass_kg + self.foot_mass_kg) * self.gravity_mps2

    @property
    def kw_m_per_n(self) -> float:
        """K_w = l / (F_T + F_H) of eq. (17) at rest on flat ground, m/N."""
        return self.foot_half_length_m / self.total_weight_n


@dataclass(frozen=True)
class PlaneState:
    """State of the planar model.

    Attributes:
        theta_rad: ankle joint angle theta (body relative to the foot), > 0 toward the toe.
        dtheta_radps: d theta / dt, rad/s.
        foot_angle_rad: foot rotation about its pivot edge, same sense as theta (> 0 on the
            toe, < 0 on the heel, 0 while FLAT).
        dfoot_angle_radps: d foot_angle / dt, rad/s.
        contact: the contact state.
    """

    theta_rad: float
    dtheta_radps: float
    foot_angle_rad: float = 0.0
    dfoot_angle_radps: float = 0.0
    contact: Contact = Contact.FLAT

    def __post_init__(self) -> None:
        """Validate values and the consistency of the contact with the foot angle."""
        for name in ('theta_rad', 'dtheta_radps', 'foot_angle_rad', 'dfoot_angle_radps'):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        try:
            contact = Contact(self.contact)
        except ValueError as exc:
            msg = f'contact must be a Contact, got {self.contact!r}'
            raise ValueError(msg) from exc
        object.__setattr__(self, 'contact', contact)
        if contact == Contact.FLAT and (self.foot_angle_rad != 0.0 or self.dfoot_angle_radps):
            msg = 'a FLAT state needs foot_angle_rad == 0 and dfoot_angle_radps == 0'
            raise ValueError(msg)
        if contact == Contact.ON_TOE and self.foot_angle_rad < 0.0:
            msg = f'ON_TOE needs foot_angle_rad >= 0, got {self.foot_angle_rad}'
            raise ValueError(msg)
        if contact == Contact.ON_HEEL and self.foot_angle_rad > 0.0:
            msg = f'ON_HEEL needs foot_angle_rad <= 0, got {self.foot_angle_rad}'
            raise ValueError(msg)

    @classmethod
    def _unchecked(cls, theta: float, omega: float, phi: float, dphi: float,
                   contact: Contact) -> PlaneState:
        """Build a state the plant produced (already consistent) without re-validating."""
        state = object.__new__(cls)
        state.__dict__.update(theta_rad=theta, dtheta_radps=omega, foot_angle_rad=phi,
                              dfoot_angle_radps=dphi, contact=contact)
        return state

    @property
    def body_angle_rad(self) -> float:
        """Body lean relative to the ground normal: theta + foot angle, rad."""
        return self.theta_rad + self.foot_angle_rad


@dataclass(frozen=True)
class ContactForces:
    """Ground reactions on the foot, ground frame.

    Attributes:
        heel_n: F_H, normal force at the heel edge (x = -l), N.
        toe_n: F_T, normal force at the toe edge (x = +l), N.
        tangential_n: total tangential (friction) force on the sole along +x, N.
    """

    heel_n: float
    toe_n: float
    tangential_n: float

    @property
    def total_n(self) -> float:
        """F_H + F_T, N."""
        return self.heel_n + self.toe_n

    def cop_m(self, foot_half_length_m: float) -> float:
        """CoP along the sole from its centre, eq. (16), m (nan if no load)."""
        total = self.heel_n + self.toe_n
        if total <= 0.0:
            return math.nan
        return foot_half_length_m * (self.toe_n - self.heel_n) / total
