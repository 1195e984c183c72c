"""CoP estimator core: whole-robot and per-foot centre of pressure from the feet's wrenches."""

from balance_controller.cop_estimator.estimator import (
    DEFAULT_CELL_X_IN_SOLE_M,
    DEFAULT_CELL_Y_IN_SOLE_M,
    CopEstimate,
    CopEstimator,
    CopEstimatorConfig,
    convex_hull,
    signed_edge_distance_m,
)

__all__ = [
    'DEFAULT_CELL_X_IN_SOLE_M',
    'DEFAULT_CELL_Y_IN_SOLE_M',
    'CopEstimate',
    'CopEstimator',
    'CopEstimatorConfig',
    'convex_hull',
    'signed_edge_distance_m',
]
