"""The CoP estimator's thresholds, each tested at, just below and just above its value."""

from __future__ import annotations

import dataclasses
import math

import pytest

from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig

CONTACT_N = 2.0  # CopEstimatorConfig.min_foot_force_n
TOTAL_N = 5.0  # CopEstimatorConfig.min_total_force_n
BELOW = math.nextafter(CONTACT_N, 0.0)
ABOVE = math.nextafter(CONTACT_N, 10.0)


def test_defaults_are_the_documented_thresholds() -> None:
    c = CopEstimatorConfig()
    assert (c.min_foot_force_n, c.min_total_force_n, c.edge_warning_m) == (2.0, 5.0, 0.005)


@pytest.mark.parametrize(('left_fz', 'contact'), [(BELOW, False), (CONTACT_N, True),
                                                  (ABOVE, True)])
def test_contact_limit_at_below_above(left_fz, contact) -> None:
    e = CopEstimator().update(0.0, (left_fz, 0.0, 0.0), (20.0, 0.0, 0.0))
    assert e.left_contact is contact and e.left_valid is contact
    assert e.support == ('double' if contact else 'right')
    # In contact the foot's force is part of the whole CoP's load; out of it, not:
    # y = (left_fz * 0.075 - 20 * 0.075) / load with the soles at y = +/-0.075 m.
    load = 20.0 + (left_fz if contact else 0.0)
    y = ((left_fz if contact else 0.0) * 0.075 - 20.0 * 0.075) / load
    assert e.cop_y_in_base_m == pytest.approx(y, abs=1e-12)
    assert math.isnan(e.left_cop_in_sole_m[0]) is not contact


@pytest.mark.parametrize(('fz', 'valid'), [(math.nextafter(TOTAL_N, 0.0), False),
                                           (TOTAL_N, True), (math.nextafter(TOTAL_N, 9), True)])
def test_minimum_total_force_at_below_above(fz, valid) -> None:
    e = CopEstimator().update(0.0, (0.0, 0.0, 0.0), (fz, 0.0, 0.0))
    assert e.valid is valid
    assert e.reason.startswith('low_force') is not valid


def test_minimum_total_force_counts_only_feet_in_contact() -> None:
    # 1.99 N + 3.01 N = 5 N in total, but the left foot is not in contact (< 2 N): 3.01 N.
    e = CopEstimator().update(0.0, (1.99, 0.0, 0.0), (3.01, 0.0, 0.0))
    assert not e.valid and e.total_force_z_n == pytest.approx(5.0)
    assert 'feet in contact carry 3.01 N < min_total_force_n 5 N' in e.reason
    e = CopEstimator().update(0.0, (2.0, 0.0, 0.0), (3.0, 0.0, 0.0))
    assert e.valid


def test_at_edge_at_below_above() -> None:
    # Both feet 10 N, CoP 0.065 m forward (My = -0.65 N m per foot): the double-support
    # polygon's front edge is x = 0.07 m, so the margin is 0.005 m (by hand).
    wrench = (10.0, 0.0, -0.65)
    e = CopEstimator().update(0.0, wrench, wrench)
    assert e.cop_x_in_base_m == pytest.approx(0.065, abs=1e-12)
    assert e.margin_m == pytest.approx(0.005, abs=1e-12)
    m = e.margin_m
    for edge, at_edge in ((math.nextafter(m, 0.0), False), (m, True),
                          (math.nextafter(m, 1.0), True)):
        cfg = dataclasses.replace(CopEstimatorConfig(), edge_warning_m=edge)
        assert CopEstimator(cfg).update(0.0, wrench, wrench).at_edge is at_edge, edge
    # and with the default 5 mm: 1 um further in is not at the edge, 1 um out is
    inside = CopEstimator().update(0.0, (10.0, 0.0, -0.6499), (10.0, 0.0, -0.6499))
    outside = CopEstimator().update(0.0, (10.0, 0.0, -0.6501), (10.0, 0.0, -0.6501))
    assert inside.margin_m == pytest.approx(0.00501, abs=1e-9) and not inside.at_edge
    assert outside.margin_m == pytest.approx(0.00499, abs=1e-9) and outside.at_edge
