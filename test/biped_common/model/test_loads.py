"""Load profiles: steps, ramps, piecewise-linear, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_common.model.loads import (
    PiecewiseLinearProfile,
    as_profile,
    constant_profile,
    ramp_profile,
    step_profile,
)


def test_step_is_right_continuous_and_left_limit_is_the_old_value():
    p = step_profile(0.25, start_s=1.0)
    assert p(0.999) == 0.0
    assert p(1.0) == 0.25
    assert p(5.0) == 0.25
    t = np.array([0.5, 1.0, 1.5])
    assert p.sample(t).tolist() == [0.0, 0.25, 0.25]
    assert p.sample(t, left=True).tolist() == [0.0, 0.0, 0.25]


def test_ramp_is_linear_over_dt():
    p = ramp_profile(0.3, start_s=1.0, ramp_s=2.0)
    assert p(0.0) == 0.0
    assert p(2.0) == pytest.approx(0.15)
    assert p(3.0) == pytest.approx(0.3)
    assert p(10.0) == pytest.approx(0.3)
    t = np.linspace(0.0, 4.0, 41)
    assert np.allclose(p.sample(t), [p(x) for x in t])


def test_piecewise_profile_scalar_and_vector_agree():
    p = PiecewiseLinearProfile((0.0, 1.0, 1.0, 3.0), (0.0, 0.1, -0.2, 0.0))
    t = np.linspace(-1.0, 4.0, 101)
    assert np.allclose(p.sample(t), [p(x) for x in t])
    assert p(0.5) == pytest.approx(0.05)
    assert p(2.0) == pytest.approx(-0.1)
    assert p.final_value == 0.0


def test_as_profile_accepts_numbers_pairs_and_profiles():
    assert as_profile(0.1)(7.0) == 0.1
    assert as_profile([(0.0, 0.0), (1.0, 1.0)])(0.5) == pytest.approx(0.5)
    c = constant_profile(0.2)
    assert as_profile(c) is c


@pytest.mark.parametrize(
    ('times', 'values', 'words'),
    [
        ((), (), 'at least one breakpoint'),
        ((0.0, 1.0), (0.0,), 'times_s has 2 entries but values has 1'),
        ((1.0, 0.0), (0.0, 1.0), 'must be sorted'),
        ((0.0, math.nan), (0.0, 1.0), 'times must be finite'),
        ((0.0, 1.0), (0.0, math.inf), 'values must be finite'),
    ],
)
def test_bad_profiles_raise(times, values, words):
    with pytest.raises(ValueError, match=words):
        PiecewiseLinearProfile(times, values)


def test_bad_ramp_and_bad_profile_like():
    with pytest.raises(ValueError, match='ramp_s must be finite and >= 0'):
        ramp_profile(0.3, 1.0, -1.0)
    with pytest.raises(ValueError, match='slope must be finite'):
        as_profile(math.nan, 'slope')
    with pytest.raises(ValueError, match='slope must be a number'):
        as_profile('steep', 'slope')
