"""Option value types: finite numbers, numbers in a `Range`, lists of numbers."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass

from biped_balance.cli_support.parsing import CliError, shown


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        msg = f'{shown(text)} is not a number'
        raise argparse.ArgumentTypeError(msg) from None
    if not math.isfinite(value):
        msg = f'{shown(text)} is not finite'
        raise argparse.ArgumentTypeError(msg)
    return value


def _range_text(lo: float | None, hi: float | None, unit: str, lo_open: bool) -> str:
    left = '(-inf' if lo is None else ('(' if lo_open else '[') + f'{lo:g}'
    right = 'inf)' if hi is None else f'{hi:g}]'
    return f'{left}, {right}' + (f' {unit}' if unit else '')


@dataclass(frozen=True)
class Range:
    """A stated range of a numeric option: [lo, hi] (or (lo, hi] with `lo_open`).

    Attributes:
        lo: lower bound (None = none).
        hi: upper bound (None = none).
        unit: SI unit for messages and help ('kg', 'rad', '').
        lo_open: the lower bound itself is refused (a mass must be > 0).
    """

    lo: float | None = None
    hi: float | None = None
    unit: str = ''
    lo_open: bool = False

    def text(self) -> str:
        """Return the range as help and error messages state it: '(0, 1000] kg'."""
        return _range_text(self.lo, self.hi, self.unit, self.lo_open)

    def contains(self, value: float) -> bool:
        """Return whether a finite value is inside the range."""
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        return self.hi is None or value <= self.hi

    def check(self, option: str, value: float) -> float:
        """Return value if it is finite and inside the range, else raise `CliError`.

        Args:
            option: the option, as the message names it.
            value: the value to check.
        """
        if not math.isfinite(value) or not self.contains(value):
            msg = f'{value:g} is outside the stated range {self.text()}'
            raise CliError(option, msg)
        return value


def finite_float(text: str) -> float:
    """Argparse type: a finite float ('nan', 'inf', '' and non-numbers are refused).

    Args:
        text: the command-line text.

    Raises:
        argparse.ArgumentTypeError: not a finite number (argparse names the option).
    """
    return _number(text.strip())


def ranged_float(rng: Range) -> Callable[[str], float]:
    """Argparse type factory: a finite float inside `rng` (checked while parsing).

    Args:
        rng: the stated range; state it in the option's help with `rng.text()`.

    Returns:
        The type function; its error names the range, argparse names the option.
    """
    def convert(text: str) -> float:
        value = _number(text.strip())
        if not rng.contains(value):
            msg = f'{value:g} is outside the stated range {rng.text()}'
            raise argparse.ArgumentTypeError(msg)
        return value

    convert.__name__ = 'number'  # argparse's fallback message says "invalid number value"
    return convert


def float_list(count: int | None = None, rng: Range | None = None
               ) -> Callable[[str], tuple[float, ...]]:
    """Argparse type factory: comma-separated finite floats, negatives allowed ('-1,1,1').

    With a `Parser`, both `--opt -1,1,1` and `--opt=-1,1,1` reach this type.

    Args:
        count: the required number of values (None = any, at least one).
        rng: the stated range of every value (None = any finite number).

    Returns:
        The type function, returning a tuple of floats.
    """
    def convert(text: str) -> tuple[float, ...]:
        parts = [p.strip() for p in text.split(',')]
        if count is not None and len(parts) != count:
            msg = f'needs {count} comma-separated values, got {len(parts)} in {text!r}'
            raise argparse.ArgumentTypeError(msg)
        values = tuple(_number(p) for p in parts)
        if rng is not None:
            for i, v in enumerate(values):
                if not rng.contains(v):
                    msg = f'value {i + 1} ({v:g}) is outside the stated range {rng.text()}'
                    raise argparse.ArgumentTypeError(msg)
        return values

    convert.__name__ = 'number list'
    return convert
