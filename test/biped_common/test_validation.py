"""The shared input validators: returned values, messages naming the field, the error class."""

import math

import pytest

from biped_common.validation import (
    check_finite,
    check_finite_tuple,
    check_in_range,
    check_int_in_range,
    check_non_negative,
    check_positive,
    check_real,
)


class _CustomError(ValueError):
    pass


def test_good_values_come_back_as_floats():
    assert check_real('x', 2) == 2.0 and isinstance(check_real('x', 2), float)
    assert check_real('x', math.inf) == math.inf
    assert check_finite('x', -1.5) == -1.5
    assert check_positive('x', 3) == 3.0
    assert check_non_negative('x', 0) == 0.0
    assert check_in_range('x', 0.5, 0.0, 1.0) == 0.5
    assert check_int_in_range('n', 3, 1, 3) == 3
    assert check_finite_tuple('v', [1, 2.5], 2) == (1.0, 2.5)


@pytest.mark.parametrize(
    ('call', 'words'),
    [
        (lambda: check_real('kf', '0.1'), "kf must be a real number, got '0.1'"),
        (lambda: check_real('kf', True), 'kf must be a real number, got True'),
        (lambda: check_real('t', 'a', expected='a number'), "t must be a number, got 'a'"),
        (lambda: check_finite('kd', math.nan), 'kd must be finite, got nan'),
        (lambda: check_positive('m', 0.0), r'm must be > 0, got 0\.0'),
        (lambda: check_non_negative('h', -1), r'h must be >= 0, got -1\.0'),
        (lambda: check_in_range('a.b', 2.0, 0.0, 1.0), r'a\.b = 2\.0 is outside \[0\.0, 1\.0\]'),
        (lambda: check_in_range('a.b', math.nan, 0.0, 1.0), r'a\.b = nan is outside'),
        (lambda: check_int_in_range('n', 1.0, 0, 5), r'n must be an integer in \[0, 5\], got 1\.0'),
        (lambda: check_int_in_range('n', False, 0, 5), 'n must be an integer'),
        (lambda: check_int_in_range('n', 6, 0, 5), r'got 6'),
        (lambda: check_finite_tuple('v', [1.0], 2), 'v: expected 2 values, got 1'),
        (lambda: check_finite_tuple('v', [1.0, math.inf], 2), r'v\[1\] = inf is not finite'),
    ],
)
def test_bad_values_raise_naming_the_field_and_value(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_the_error_class_is_the_callers():
    with pytest.raises(_CustomError, match='x must be finite'):
        check_finite('x', math.inf, error=_CustomError)
    with pytest.raises(_CustomError, match='outside'):
        check_in_range('x', -1.0, 0.0, 1.0, error=_CustomError)
    with pytest.raises(_CustomError, match='integer'):
        check_int_in_range('x', 'a', 0, 1, error=_CustomError)
    with pytest.raises(_CustomError, match='expected 3 values'):
        check_finite_tuple('x', (), 3, error=_CustomError)
