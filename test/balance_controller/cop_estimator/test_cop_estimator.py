"""CoP estimator core: hand-computed CoPs, trust and clip rules, margin, eq. (16), bad input."""

from __future__ import annotations

import dataclasses
import math

import pytest

from balance_controller.cop_estimator import (
    CopEstimate,
    CopEstimator,
    CopEstimatorConfig,
    convex_hull,
    signed_edge_distance_m,
)

L = 0.07  # half foot length: cells at x = +/-0.07 m
W = 0.04  # half foot width: cells at y = +/-0.04 m
SOLE_Y = 0.075  # sole centres at y = +/-0.075 m in base_footprint


def cells(left: tuple[float, float, float, float] = (0.0,) * 4,
          right: tuple[float, float, float, float] = (0.0,) * 4) -> list[float]:
    """8 cell forces in CELL_NAMES order: (front_left, front_right, rear_left, rear_right)."""
    return [*left, *right]


@pytest.fixture
def est() -> CopEstimator:
    return CopEstimator()


def test_symmetric_stance_is_zero(est) -> None:
    e = est.update_from_cells(1.25, cells((5.0,) * 4, (5.0,) * 4))
    assert e.valid and e.reason == ''
    assert e.stamp_s == 1.25
    assert (e.cop_x_in_base_m, e.cop_y_in_base_m) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert e.left_cop_in_sole_m == pytest.approx((0.0, 0.0), abs=1e-12)
    assert e.right_cop_in_sole_m == pytest.approx((0.0, 0.0), abs=1e-12)
    assert e.total_force_z_n == pytest.approx(40.0)
    assert e.support == 'double' and e.left_contact and e.right_contact
    assert not (e.clipped or e.left_clipped or e.right_clipped or e.at_edge)
    # Polygon = both soles' cells: x in [-0.07, 0.07], y in [-0.115, 0.115].
    assert e.margin_m == pytest.approx(L)


def test_wrench_and_cells_agree(est) -> None:
    forces = cells((6.0, 4.0, 3.0, 2.0), (7.0, 5.0, 1.0, 2.0))
    a = est.update_from_cells(0.0, forces)
    # The same wrenches by hand: Fz = sum f, Mx = sum y f, My = -sum x f.
    left = (15.0, W * (6 - 4 + 3 - 2), -L * (6 + 4 - 3 - 2))
    right = (15.0, W * (7 - 5 + 1 - 2), -L * (7 + 5 - 1 - 2))
    b = est.update(0.0, left, right)
    for f in dataclasses.fields(CopEstimate):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        assert va == pytest.approx(vb, abs=1e-12), f.name


def test_weight_on_front_cells_moves_cop_forward(est) -> None:
    # 8 N on each front cell, 2 N on each rear one: x = (16 L - 4 L) / 20 = 0.6 L per foot.
    e = est.update_from_cells(0.0, cells((8.0, 8.0, 2.0, 2.0), (8.0, 8.0, 2.0, 2.0)))
    assert e.cop_x_in_base_m == pytest.approx(0.6 * L)
    assert e.cop_y_in_base_m == pytest.approx(0.0, abs=1e-12)
    assert e.left_cop_in_sole_m == pytest.approx((0.6 * L, 0.0))
    assert e.sagittal_p_cop_m == e.cop_x_in_base_m > 0.0
    assert e.margin_m == pytest.approx(0.4 * L)  # to the front edge


def test_weight_on_left_foot_moves_cop_left(est) -> None:
    # 30 N left, 10 N right, both centred: y = (30 * 0.075 - 10 * 0.075) / 40.
    e = est.update(0.0, (30.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    assert e.cop_y_in_base_m == pytest.approx(SOLE_Y * 0.5)
    assert e.frontal_p_cop_m == e.cop_y_in_base_m > 0.0  # joints.py: CoP y = +P_CoP


def test_one_foot_lifted_cop_in_that_foot(est) -> None:
    # Right foot lifted (0 N): polygon = left sole only; CoP = left foot CoP + sole offset.
    e = est.update_from_cells(0.0, cells((12.0, 8.0, 12.0, 8.0), (0.0,) * 4))
    y_in_sole = W * (12 - 8 + 12 - 8) / 40.0
    assert e.support == 'left' and e.left_contact and not e.right_contact
    assert e.valid and not e.right_valid
    assert all(math.isnan(v) for v in e.right_cop_in_sole_m)
    assert e.left_cop_in_sole_m == pytest.approx((0.0, y_in_sole))
    assert (e.cop_x_in_base_m, e.cop_y_in_base_m) == pytest.approx((0.0, SOLE_Y + y_in_sole))
    # Margin to the left sole's right/left edges (y = 0.035 .. 0.115): 0.04 - 0.008.
    assert e.margin_m == pytest.approx(W - y_in_sole)
    poly = est.support_polygon_in_base_m(True, False)
    expected = ((-L, SOLE_Y - W), (L, SOLE_Y - W), (L, SOLE_Y + W), (-L, SOLE_Y + W))
    assert len(poly) == 4
    for p, q in zip(poly, expected, strict=True):
        assert p == pytest.approx(q)
    assert est.support_polygon_in_base_m(False, False) == ()


def test_foot_below_min_force_is_out_of_the_polygon(est) -> None:
    # 1.5 N on the right foot (< 2 N): not in contact, its force not in the whole CoP.
    e = est.update(0.0, (30.0, 0.0, 0.0), (1.5, 0.0, 0.0))
    assert e.support == 'left' and not e.right_valid
    assert e.cop_y_in_base_m == pytest.approx(SOLE_Y)
    assert e.total_force_z_n == pytest.approx(31.5)


def test_below_min_total_force_invalid(est) -> None:
    e = est.update(0.0, (2.2, 0.0, 0.0), (2.2, 0.0, 0.0))  # both feet in contact, 4.4 < 5 N
    assert not e.valid and e.reason.startswith('low_force:')
    assert math.isnan(e.cop_x_in_base_m) and math.isnan(e.margin_m)
    assert e.left_valid and e.right_valid  # each foot alone is trusted (>= 2 N)
    unloaded = est.update(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert not unloaded.valid and unloaded.support == 'none'
    assert not (unloaded.left_valid or unloaded.right_valid)


def test_outside_polygon_clipped_and_flagged(est) -> None:
    # Left foot: CoP 0.1 m forward (My = -0.1 * Fz), beyond the front cells at 0.07.
    e = est.update(0.0, (20.0, 0.0, -2.0), (20.0, 0.0, 0.0))
    assert e.left_clipped and not e.right_clipped
    assert e.left_cop_in_sole_m == pytest.approx((L, 0.0))
    # Whole CoP x = 0.05: inside; not clipped.
    assert e.cop_x_in_base_m == pytest.approx(0.05) and not e.clipped
    # Both feet far forward: the whole CoP x = 0.1 is clipped to the front edge.
    f = est.update(0.0, (20.0, 0.0, -2.0), (20.0, 0.0, -2.0))
    assert f.valid and f.clipped and f.at_edge
    assert f.cop_x_in_base_m == pytest.approx(L)
    assert f.margin_m == pytest.approx(-(0.1 - L))  # outside by 3 cm


def test_clip_to_corner() -> None:
    hull = convex_hull([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
    d, p = signed_edge_distance_m(hull, 4.0, 5.0)
    assert p == pytest.approx((1.0, 1.0)) and d == pytest.approx(-5.0)
    d, p = signed_edge_distance_m(hull, 0.5, 0.0)
    assert p == (0.5, 0.0) and d == pytest.approx(0.5)
    d, p = signed_edge_distance_m(hull, 1.0, 0.2)
    assert d == pytest.approx(0.0, abs=1e-15) and p == (1.0, 0.2)


def test_convex_hull_drops_interior_and_collinear_points() -> None:
    pts = [(0.0, 0.0), (2.0, 0.0), (1.0, 0.0), (2.0, 2.0), (0.0, 2.0), (1.0, 1.0)]
    assert convex_hull(pts) == ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0))


@pytest.mark.parametrize(('heel_n', 'toe_n'), [(10.0, 10.0), (15.0, 5.0), (2.0, 18.0),
                                                (0.0, 20.0), (20.0, 0.0)])
def test_two_contact_foot_matches_eq16(est, heel_n, toe_n) -> None:
    # Sagittal two-contact foot: F_H split over the rear cells, F_T over the front cells.
    e = est.update_from_cells(0.0, cells((toe_n / 2, toe_n / 2, heel_n / 2, heel_n / 2),
                                         (toe_n / 2, toe_n / 2, heel_n / 2, heel_n / 2)))
    p16 = (toe_n * L - heel_n * L) / (toe_n + heel_n)  # eq. (16)
    assert e.left_cop_in_sole_m[0] == pytest.approx(p16, abs=1e-12)
    assert e.sagittal_p_cop_m == pytest.approx(p16, abs=1e-12)
    # A heel or toe force reaching zero puts the CoP on the edge (the supervisor's fall hint).
    assert e.at_edge == (min(heel_n, toe_n) == 0.0)
    if min(heel_n, toe_n) == 0.0:
        assert e.margin_m == pytest.approx(0.0, abs=1e-12) and not e.clipped


def test_frontal_two_contact_matches_eq16(est) -> None:
    # Frontal plane of one foot: toe edge = left cells (+y), heel edge = right cells (-y).
    toe_n, heel_n = 14.0, 6.0
    e = est.update_from_cells(0.0, cells((toe_n / 2, heel_n / 2, toe_n / 2, heel_n / 2)))
    assert e.left_cop_in_sole_m[1] == pytest.approx((toe_n * W - heel_n * W) / (toe_n + heel_n))


def test_margin_to_the_edge(est) -> None:
    # Double stance, CoP at (0.05, 0.1): nearest edge is the left one (y = 0.115).
    fz = 20.0
    lx, ly = 0.05, 0.1 - SOLE_Y + 0.1  # left foot CoP chosen so the whole CoP is (0.05, 0.1)
    rx, ry = 0.05, 0.1 + SOLE_Y - 0.1
    e = est.update(0.0, (fz, ly * fz, -lx * fz), (fz, ry * fz, -rx * fz))
    assert (e.cop_x_in_base_m, e.cop_y_in_base_m) == pytest.approx((0.05, 0.1))
    assert e.margin_m == pytest.approx(SOLE_Y + W - 0.1)
    assert not e.at_edge  # 0.015 > 0.005
    assert e.left_clipped  # its own CoP (y = 0.125) is beyond its cells at 0.04


def test_moved_sole_positions(est) -> None:
    # Left foot swung 0.05 m forward this cycle: CoP and polygon follow the given sole.
    e = est.update(0.0, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0),
                   left_sole_in_base_m=(0.05, SOLE_Y))
    assert e.cop_x_in_base_m == pytest.approx(0.025)
    # Hull (-0.07, -0.115) (0.07, -0.115) (0.12, 0.035) (0.12, 0.115) (-0.02, 0.115)
    # (-0.07, -0.035): the slanted edges are nearest to (0.025, 0), e.g. from
    # (0.07, -0.115) along (0.05, 0.15): |(0.05, 0.15) x (-0.045, 0.115)| / |(0.05, 0.15)|.
    assert e.margin_m == pytest.approx(0.0125 / math.hypot(0.05, 0.15))
    assert est.update(0.0, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0)).cop_x_in_base_m == 0.0


@pytest.mark.parametrize(('left', 'right', 'field'), [
    ((math.nan, 0.0, 0.0), (20.0, 0.0, 0.0), 'left Fz'),
    ((20.0, math.inf, 0.0), (20.0, 0.0, 0.0), 'left Mx'),
    ((20.0, 0.0, 0.0), (20.0, 0.0, -math.inf), 'right My'),
])
def test_non_finite_input_invalid(est, left, right, field) -> None:
    e = est.update(0.0, left, right)
    assert not e.valid and e.reason.startswith('non_finite_input:') and field in e.reason
    assert math.isnan(e.cop_x_in_base_m) and math.isnan(e.sagittal_p_cop_m)
    assert not e.clipped and not e.at_edge


def test_non_finite_foot_keeps_the_other_foot(est) -> None:
    e = est.update(0.0, (math.nan, 0.0, 0.0), (20.0, 0.8, 0.0))
    assert not e.valid and not e.left_valid and e.right_valid
    assert e.right_cop_in_sole_m == pytest.approx((0.0, 0.04))


def test_non_finite_stamp_and_cells_invalid(est) -> None:
    assert 'stamp_s' in est.update(math.nan, (20.0, 0, 0), (20.0, 0, 0)).reason
    e = est.update_from_cells(0.0, cells((5.0, math.nan, 5.0, 5.0), (5.0,) * 4))
    assert not e.valid and 'left Fz' in e.reason


@pytest.mark.parametrize(('call', 'kind'), [
    (lambda est: est.update(0.0, (20.0, 0.0), (20.0, 0.0, 0.0)), 'bad_input: left_wrench'),
    (lambda est: est.update(0.0, (20.0, 0.0, 0.0), None), 'bad_input: right_wrench'),
    (lambda est: est.update('now', (20.0, 0.0, 0.0), (20.0, 0.0, 0.0)), 'bad_input: stamp_s'),
    (lambda est: est.update_from_cells(0.0, [1.0] * 7), 'bad_input: cell_forces_n'),
    (lambda est: est.update_from_cells(0.0, ['x'] * 8), 'bad_input: cell_forces_n'),
    # an int too large for a float: float() raises OverflowError
    (lambda est: est.update(0.0, (10**400, 0.0, 0.0), (20.0, 0.0, 0.0)), 'bad_input: left_wrench'),
    (lambda est: est.update(10**400, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0)), 'bad_input: stamp_s'),
    (lambda est: est.update(0.0, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0),
                            right_sole_in_base_m=(0.0, -(10**400))),
     'bad_input: right_sole_in_base_m'),
    (lambda est: est.update_from_cells(0.0, [10**400] + [1.0] * 7), 'bad_input: cell_forces_n'),
])
def test_malformed_input_never_raises(est, call, kind) -> None:
    e = call(est)
    assert isinstance(e, CopEstimate) and not e.valid and e.reason.startswith(kind)


def test_estimate_is_frozen(est) -> None:
    e = est.update(0.0, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.valid = False  # type: ignore[misc]


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('min_foot_force_n', 0.0, 'min_foot_force_n must be > 0'),
    ('min_foot_force_n', math.nan, 'min_foot_force_n must be finite'),
    ('min_total_force_n', -1.0, 'min_total_force_n must be > 0'),
    ('min_total_force_n', True, 'min_total_force_n must be a real number'),
    ('edge_warning_m', -0.001, 'edge_warning_m must be >= 0'),
    ('left_sole_in_base_m', (0.0,), 'left_sole_in_base_m: expected 2 values'),
    ('right_sole_in_base_m', (0.0, math.inf), r'right_sole_in_base_m\[1\] must be finite'),
    ('right_sole_in_base_m', 'ab', 'right_sole_in_base_m must be a sequence'),
    ('cell_x_in_sole_m', (0.07,) * 4, 'cell_x_in_sole_m: expected 8 values'),
    ('cell_y_in_sole_m', (0.04, -0.04, 0.04, 'a', 0.04, -0.04, 0.04, -0.04),
     r'cell_y_in_sole_m\[3\] must be a real number'),
    ('cell_y_in_sole_m', (0.0,) * 8, 'the left foot cells .* span no area'),
])
def test_bad_parameters_rejected(field, value, match) -> None:
    with pytest.raises(ValueError, match=match):
        CopEstimatorConfig(**{field: value})


def test_bad_config_type_rejected() -> None:
    with pytest.raises(ValueError, match='config must be a CopEstimatorConfig'):
        CopEstimator({'min_foot_force_n': 2.0})  # type: ignore[arg-type]


def test_config_normalises_to_floats() -> None:
    c = CopEstimatorConfig(left_sole_in_base_m=[0, 1], min_foot_force_n=3)
    assert c.left_sole_in_base_m == (0.0, 1.0) and isinstance(c.min_foot_force_n, float)


@pytest.mark.parametrize(('left', 'right', 'sole'), [
    ((20.0, 1e308, 1e308), (20.0, 0.0, 0.0), None),  # a foot CoP ~5e306 m: its squared
    ((20.0, 0.0, 0.0), (20.0, -1e308, 1e308), None),  # distance overflows
    ((20.0, 0.0, 0.0), (20.0, 0.0, 0.0), (1e300, 0.0)),  # the whole CoP's (a sole far away)
])
def test_finite_but_huge_values_give_an_invalid_estimate_not_an_exception(est, left, right,
                                                                          sole):
    e = est.update(0.5, left, right, left_sole_in_base_m=sole)
    assert not e.valid
    assert e.stamp_s == 0.5
    assert e.reason.startswith('bad_input: CoP out of range'), e.reason
