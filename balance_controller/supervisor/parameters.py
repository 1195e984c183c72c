"""The balance node's gain and model parameters as data: names, units and declared ranges.

The nodes declare these parameters with these ranges (a value outside is refused by rcl at
start-up and by ``ros2 param set``); tools that write parameter files (``biped-balance
tune``) check against the same table, without importing rclpy.
"""

from __future__ import annotations

import math
from typing import Final

#: Gains settable at run time, per plane: field -> (description, unit, lo, hi).
GAIN_PARAMETERS: Final[dict[str, tuple[str, str, float, float]]] = {
    'kd': ('K_d, damping of law (20)', 'N·m·s/rad', 0.0, 100.0),
    'kp': ('K_p, stiffness of law (20)', 'N·m/rad', 0.0, 1000.0),
    'kf': ('K_f, integral gain on the CoP error (CoP form) or force error', 'N·m/(m·s)',
           0.0, 100000.0),
    'pd_m': ('P_d, desired CoP of law (20)', 'm', -0.2, 0.2),
    'dalpha_rad': ('dalpha, gravity compensation angle error of law (22)', 'rad', -0.5, 0.5),
}

#: Model parameters per plane (read-only): PlaneParams field -> (description, unit, lo, hi).
MODEL_PARAMETERS: Final[dict[str, tuple[str, str, float, float]]] = {
    'body_mass_kg': ('M, body mass above the ankles', 'kg', 0.01, 1000.0),
    'com_distance_m': ('L, ankle to body CoM', 'm', 0.001, 10.0),
    'body_inertia_kgm2': ('I, body inertia about the ankle axis', 'kg·m²', 1e-6, 1000.0),
    'foot_mass_kg': ('m, foot mass', 'kg', 0.0, 100.0),
    'foot_half_length_m': ('l, ankle to heel or toe edge (half-width in the frontal plane)',
                           'm', 0.001, 1.0),
    'ankle_height_m': ('h, ankle axis above the sole', 'm', 0.0, 1.0),
}


def range_refusal(name: str, value: float) -> str | None:
    """Why a `<plane>.<field>` gain or model value is outside its declared range, or None.

    Args:
        name: the parameter's name, e.g. 'sagittal.kp'.
        value: its value.

    Returns:
        None if within [lo, hi] (finite), else the reason, naming the range.

    Raises:
        KeyError: `name` is not a gain or model parameter.
    """
    _, _, field = name.partition('.')
    table = GAIN_PARAMETERS if field in GAIN_PARAMETERS else MODEL_PARAMETERS
    _, unit, lo, hi = table[field]
    if not (math.isfinite(value) and lo <= value <= hi):
        return (f'{name} = {value:g} is outside its declared range [{lo:g}, {hi:g}]'
                f'{" " + unit if unit else ""}')
    return None
