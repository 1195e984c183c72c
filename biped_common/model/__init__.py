"""Robot model of the paper's Fig. 2 and the joint/cell conventions."""

from biped_common.model.dynamics import stationary_angle_rad
from biped_common.model.params import (
    DEFAULT_BODY_INERTIA_KGM2,
    DEFAULT_FOOT_MASS_KG,
    Contact,
    ContactForces,
    PlaneParams,
    PlaneState,
)
from biped_common.model.plant import PlanePlant

__all__ = [
    'DEFAULT_BODY_INERTIA_KGM2',
    'DEFAULT_FOOT_MASS_KG',
    'Contact',
    'ContactForces',
    'PlaneParams',
    'PlanePlant',
    'PlaneState',
    'stationary_angle_rad',
]
