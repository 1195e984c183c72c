"""Input validators shared by both packages: return the checked value or raise, naming the field."""

from __future__ import annotations

import math
from collections.abc import Sequence


def check_real(name: str, value: object, *, error: type[ValueError] = ValueError,
               expected: str = 'a real number') -> float:
    """Return `value` as a float if it is an int or a float (not a bool), else raise.

    Args:
        name: the field, as the message names it.
        value: the value to check.
        error: the exception raised (ValueError or a subclass).
        expected: what the message says the value must be.

    Raises:
        ValueError: (or `error`) naming the field and the value.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        msg = f'{name} must be {expected}, got {value!r}'
        raise error(msg)
    return float(value)


def check_finite(name: str, value: object, *, error: type[ValueError] = ValueError,
                 expected: str = 'a real number') -> float:
    """Return `value` as a float if it is a finite real number, else raise (see `check_real`)."""
    x = check_real(name, value, error=error, expected=expected)
    if not math.isfinite(x):
        msg = f'{name} must be finite, got {value!r}'
        raise error(msg)
    return x


def check_positive(name: str, value: object, *, error: type[ValueError] = ValueError) -> float:
    """Return `value` as a float if it is finite and > 0, else raise (see `check_real`)."""
    x = check_finite(name, value, error=error)
    if x <= 0.0:
        msg = f'{name} must be > 0, got {x}'
        raise error(msg)
    return x


def check_non_negative(name: str, value: object, *,
                       error: type[ValueError] = ValueError) -> float:
    """Return `value` as a float if it is finite and >= 0, else raise (see `check_real`)."""
    x = check_finite(name, value, error=error)
    if x < 0.0:
        msg = f'{name} must be >= 0, got {x}'
        raise error(msg)
    return x


def check_in_range(name: str, value: object, lo: float, hi: float, *,
                   error: type[ValueError] = ValueError, expected: str = 'a real number') -> float:
    """Return `value` as a float if it is a number in [lo, hi] (so finite), else raise.

    Raises:
        ValueError: (or `error`) naming the field, the value and the range; a non-finite
            value is outside every range.
    """
    x = check_real(name, value, error=error, expected=expected)
    if not math.isfinite(x) or not lo <= x <= hi:
        msg = f'{name} = {value!r} is outside [{lo}, {hi}]'
        raise error(msg)
    return x


def check_int_in_range(name: str, value: object, lo: int, hi: int, *,
                       error: type[ValueError] = ValueError) -> int:
    """Return `value` if it is an int (not a bool) in [lo, hi], else raise."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        msg = f'{name} must be an integer in [{lo}, {hi}], got {value!r}'
        raise error(msg)
    return value


def check_finite_tuple(name: str, values: Sequence[float], length: int, *,
                       error: type[ValueError] = ValueError) -> tuple[float, ...]:
    """Return `values` as a tuple of `length` finite floats (each converted with float()).

    Raises:
        ValueError: (or `error`) naming the field: the wrong length, or the index and the
            value of the first non-finite entry.
    """
    out = tuple(float(v) for v in values)
    if len(out) != length:
        msg = f'{name}: expected {length} values, got {len(out)}'
        raise error(msg)
    for i, v in enumerate(out):
        if not math.isfinite(v):
            msg = f'{name}[{i}] = {v} is not finite'
            raise error(msg)
    return out
