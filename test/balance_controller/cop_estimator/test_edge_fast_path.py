"""The estimator's fast inside test and unpacking against the reference paths they replace."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig, estimator
from balance_controller.cop_estimator.estimator import (
    convex_hull,
    edge_distance_m,
    edge_table,
    inside_margin_m,
    signed_edge_distance_m,
)

#: |fast - reference| margin allowed inside: the two formulas round differently, by a
#: few ulps of the coordinates (~0.1 m here), never more.
MARGIN_TOL_M = 1e-16


def _random_hull(rng: random.Random, n: int) -> tuple[tuple[float, float], ...]:
    return convex_hull([(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)) for _ in range(n)])


def _check_against_reference(hull, x: float, y: float) -> str:
    """Assert edge_distance_m agrees with signed_edge_distance_m; return 'in' / 'out'."""
    ref_d, ref_p = signed_edge_distance_m(hull, x, y)
    d, p = edge_distance_m(hull, edge_table(hull), x, y)
    assert (d < 0.0) == (ref_d < 0.0), (hull, x, y)
    if ref_d < 0.0:  # outside: the reference itself, bit for bit
        assert (d, p) == (ref_d, ref_p)
        return 'out'
    assert p == ref_p == (x, y)
    assert abs(d - ref_d) <= MARGIN_TOL_M, (hull, x, y, d, ref_d)
    return 'in'


def test_random_points_and_polygons_match_the_reference() -> None:
    rng = random.Random(7)
    seen = {'in': 0, 'out': 0}
    for _ in range(3000):
        hull = _random_hull(rng, rng.randint(3, 9))
        if len(hull) < 3:
            continue
        seen[_check_against_reference(hull, rng.uniform(-0.25, 0.25),
                                      rng.uniform(-0.25, 0.25))] += 1
    assert seen['in'] > 500 and seen['out'] > 500


def test_points_on_the_edge_and_at_vertices_are_inside_with_zero_margin() -> None:
    hull = convex_hull([(-0.07, -0.115), (0.07, -0.115), (0.07, 0.115), (-0.07, 0.115)])
    for x, y in [*hull, (0.07, 0.0), (-0.07, 0.03), (0.01, 0.115), (0.0, -0.115)]:
        assert _check_against_reference(hull, x, y) == 'in'
        assert inside_margin_m(edge_table(hull), x, y) == 0.0
    for x, y in [(0.07 + 1e-12, 0.0), (0.0, -0.115 - 1e-12), (0.08, 0.12)]:
        assert _check_against_reference(hull, x, y) == 'out'
        assert inside_margin_m(edge_table(hull), x, y) == -1.0


def test_degenerate_polygons_use_the_reference() -> None:
    for points in ([(0.0, 0.0)], [(0.0, 0.0), (0.1, 0.0)], [(0.0, 0.0), (0.1, 0.1), (0.2, 0.2)]):
        hull = convex_hull(points)
        assert edge_table(hull) is None
    assert edge_table([(0.0, 0.0), (0.1, 0.0), (0.1, 0.0), (0.0, 0.1)]) is None  # zero-length edge
    seg = convex_hull([(0.0, 0.0), (0.1, 0.0)])
    for x, y in [(0.05, 0.0), (0.05, 0.01), (-0.1, 0.0)]:
        assert edge_distance_m(seg, None, x, y) == signed_edge_distance_m(seg, x, y)


def test_non_finite_points_are_not_inside() -> None:
    hull = convex_hull([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])
    edges = edge_table(hull)
    for x, y in [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.inf), (1e308, 1e308)]:
        assert inside_margin_m(edges, x, y) == -1.0
        assert _outcome(edge_distance_m, hull, edges, x, y) == _outcome(
            signed_edge_distance_m, hull, x, y)


def _outcome(fn, *args) -> str:
    """The repr of fn(*args), or of the error it raises (1e308 overflows the reference)."""
    try:
        return repr(fn(*args))
    except ArithmeticError as exc:
        return repr(exc)


@pytest.fixture
def reference_estimator(monkeypatch) -> CopEstimator:
    """An estimator built without edge tables: every margin through the reference."""
    with monkeypatch.context() as m:
        m.setattr(estimator, 'edge_table', lambda hull: None)
        return CopEstimator()


def _same_estimate(a, b) -> None:
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if f.name == 'margin_m' and a.valid and b.valid:
            assert abs(va - vb) <= MARGIN_TOL_M, (va, vb)
        else:
            assert repr(va) == repr(vb), (f.name, va, vb)


def test_estimates_match_the_reference_estimator(reference_estimator) -> None:
    assert not reference_estimator.uses_edge_tables
    fast = CopEstimator()
    assert fast.uses_edge_tables
    rng = random.Random(3)
    specials = (math.nan, math.inf, 0.0, 2.0, 1.999, 5.0, 1e308)
    for k in range(4000):
        def wrench():
            fz = rng.choice(specials) if rng.random() < 0.05 else rng.uniform(-5.0, 50.0)
            return (fz, rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0))
        left, right = wrench(), wrench()
        _same_estimate(fast.update(k * 1e-3, left, right),
                       reference_estimator.update(k * 1e-3, left, right))


def test_a_sum_that_overflows_is_not_a_non_finite_input() -> None:
    e = CopEstimator().update(0.0, (1e308, 0.0, 0.0), (1e308, 0.0, 0.0))
    assert 'non_finite' not in e.reason
    assert e.left_contact and e.right_contact


@pytest.mark.parametrize(('wrench', 'reason'), [
    ((20.0, 0.0), 'bad_input: left_wrench: not enough values to unpack (expected 3, got 2)'),
    ((20.0, 0.0, 0.0, 1.0), 'bad_input: left_wrench: too many values to unpack (expected 3)'),
    (('x', 0.0), "bad_input: left_wrench: could not convert string to float: 'x'"),
    ((20.0, 0.0, 0.0, 'x'), "bad_input: left_wrench: could not convert string to float: 'x'"),
    (None, "bad_input: left_wrench: 'NoneType' object is not iterable"),
])
def test_bad_wrench_reasons_are_the_generators(wrench, reason) -> None:
    # The unpacking converts in order, as the generator it replaced did: a bad number
    # before a bad count is reported first.
    assert CopEstimator().update(0.0, wrench, (20.0, 0.0, 0.0)).reason == reason


def test_an_iterator_wrench_and_a_custom_sole_are_accepted() -> None:
    est = CopEstimator(CopEstimatorConfig())
    a = est.update(0.0, iter([20.0, 0.1, 0.2]), (20.0, 0.0, 0.0),
                   left_sole_in_base_m=iter([0.0, 0.075]))
    b = est.update(0.0, (20.0, 0.1, 0.2), (20.0, 0.0, 0.0))
    _same_estimate(a, b)
