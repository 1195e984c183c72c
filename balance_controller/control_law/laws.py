"""The paper's balance laws (1), (2), (19), (20), (22) as one parametrised law."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from biped_common.model.params import PlaneParams
from biped_common.validation import check_finite


class LawKind(enum.StrEnum):
    """Which family of the paper's laws.

    - ``NO_GC`` ('no-gc'): law (1), force error ``F_H - F_T`` (minus F_d: law (19) without
      gravity compensation).
    - ``GC`` ('gc'): law (2); with ``fd_n`` it is (19), with ``dalpha_rad`` it is (22).
    - ``GC_COP`` ('gc-cop'): law (20), CoP error ``P_d - P_CoP``, gain in CoP units.
    """

    NO_GC = 'no-gc'
    GC = 'gc'
    GC_COP = 'gc-cop'

    @property
    def gravity_compensated(self) -> bool:
        """True if the law has the -M g L sin(theta - dalpha) term."""
        return self is not LawKind.NO_GC

    @property
    def cop_form(self) -> bool:
        """True if the integral is of the CoP error (law 20)."""
        return self is LawKind.GC_COP


#: The paper's equation numbers and the kind that implements each.
EQUATION_KINDS: dict[int, LawKind] = {
    1: LawKind.NO_GC,
    2: LawKind.GC,
    19: LawKind.GC,
    20: LawKind.GC_COP,
    22: LawKind.GC,
}


@dataclass(frozen=True)
class BalanceLaw:
    """Gains and options of the balance law, validated.

    ``tau = -Kd dtheta + Kp (theta_d - theta) + Kf * integral(e) dt - G sin(theta - dalpha)``
    with ``e = F_H - F_T - F_d`` (force form) or ``e = P_d - P_CoP`` (CoP form, law 20),
    ``G = M g L`` for the gravity-compensated kinds and 0 for law (1).

    Attributes:
        kind: LawKind (or its string value).
        kd: K_d, N·m·s/rad.
        kp: K_p, N·m/rad.
        kf: K_f; N·m/(N·s) for the force form, N·m/(m·s) for the CoP form (docs/conventions.md:
            the CoP-unit gain is the force-unit gain divided by K_w = l / (F_T + F_H)).
        theta_d_rad: theta_d, rad.
        fd_n: F_d of law (19), N (force forms only).
        pd_m: P_d of law (20), m (CoP form only).
        dalpha_rad: the compensation error dalpha of law (22), rad (compensated kinds only).
        gravity_moment_nm: G used by the compensation; None = the model's exact M g L.
        torque_limit_nm: symmetric torque saturation, N·m; None (default) = none.
        integral_limit: |integral| bound for anti-windup (units of e·s); None = none. When
            set, or with a torque limit, the integral also stops while the torque saturates
            in the direction the error pushes (conditional integration).
    """

    kind: LawKind = LawKind.GC
    kd: float = 1.25
    kp: float = 6.0
    kf: float = 0.075
    theta_d_rad: float = 0.0
    fd_n: float = 0.0
    pd_m: float = 0.0
    dalpha_rad: float = 0.0
    gravity_moment_nm: float | None = None
    torque_limit_nm: float | None = None
    integral_limit: float | None = None

    def __post_init__(self) -> None:
        """Validate; raise ValueError with the reason."""
        try:
            kind = LawKind(self.kind)
        except ValueError as exc:
            names = ', '.join(k.value for k in LawKind)
            msg = f'unknown law kind {self.kind!r} (expected one of {names})'
            raise ValueError(msg) from exc
        object.__setattr__(self, 'kind', kind)
        for name in ('kd', 'kp', 'kf', 'theta_d_rad', 'fd_n', 'pd_m', 'dalpha_rad'):
            object.__setattr__(self, name, check_finite(name, getattr(self, name)))
        if kind.cop_form and self.fd_n != 0.0:
            msg = 'fd_n (law 19) needs a force-form law (no-gc or gc); use pd_m with gc-cop'
            raise ValueError(msg)
        if not kind.cop_form and self.pd_m != 0.0:
            msg = 'pd_m (law 20) needs the gc-cop law; use fd_n with the force forms'
            raise ValueError(msg)
        if not kind.gravity_compensated and self.dalpha_rad != 0.0:
            msg = 'dalpha_rad (law 22) needs a gravity-compensated law (gc or gc-cop)'
            raise ValueError(msg)
        for name in ('gravity_moment_nm', 'torque_limit_nm', 'integral_limit'):
            value = getattr(self, name)
            if value is None:
                continue
            value = check_finite(name, value)
            if value <= 0.0 and name != 'gravity_moment_nm':
                msg = f'{name} must be > 0 (or None for no limit), got {value}'
                raise ValueError(msg)
            if value < 0.0:
                msg = f'{name} must be >= 0, got {value}'
                raise ValueError(msg)
            object.__setattr__(self, name, value)

    @classmethod
    def for_equation(cls, equation: int, **kwargs: float) -> BalanceLaw:
        """Build the law of the paper's equation number (1, 2, 19, 20 or 22)."""
        if equation not in EQUATION_KINDS:
            msg = f'no balance law with equation number {equation!r} (use 1, 2, 19, 20, 22)'
            raise ValueError(msg)
        return cls(kind=EQUATION_KINDS[equation], **kwargs)

    def compensation_moment_nm(self, params: PlaneParams) -> float:
        """G, the amplitude of the gravity compensation term actually applied, N·m."""
        if not self.kind.gravity_compensated:
            return 0.0
        if self.gravity_moment_nm is not None:
            return self.gravity_moment_nm
        return params.gravity_moment_nm


def cop_gain_from_force_gain(kf_force: float, params: PlaneParams) -> float:
    """The CoP-unit K_f of law (20) equivalent to a force-unit K_f: ``Kf / K_w``."""
    return kf_force / params.kw_m_per_n


def law_coefficients(law: BalanceLaw, params: PlaneParams) -> tuple[float, ...]:
    """Constants of `law_torque`: ``(b0, kd, kp, kf, gs, gc)``.

    ``tau = b0 - kd w - kp theta + kf z - gs sin(theta) + gc cos(theta)`` with
    ``b0 = kp theta_d``, ``gs = G cos(dalpha)``, ``gc = G sin(dalpha)``: the expansion of
    ``-G sin(theta - dalpha)``, so the law reuses sin(theta) and cos(theta).
    """
    g_nm = law.compensation_moment_nm(params)
    return (
        law.kp * law.theta_d_rad,
        law.kd,
        law.kp,
        law.kf,
        g_nm * math.cos(law.dalpha_rad),
        g_nm * math.sin(law.dalpha_rad),
    )
