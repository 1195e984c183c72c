"""Numerical failures inside numpy and scipy turned into one-line option errors."""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from biped_balance.cli_support.parsing import CliError

#: Library modules whose exceptions are numerical failures, never the user's own words.
_NUMERIC_PACKAGES = ('numpy', 'scipy')


def _raised_in(exc: BaseException, packages: Iterable[str]) -> bool:
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return False
    module = last.tb_frame.f_globals.get('__name__', '')
    return module.split('.', 1)[0] in tuple(packages)


def _kind(exc: BaseException) -> str:
    text = str(exc).lower()
    if 'overflow' in text or isinstance(exc, OverflowError):
        return 'a number overflowed'
    if 'divide by zero' in text or isinstance(exc, ZeroDivisionError):
        return 'a division by zero occurred'
    if 'invalid value' in text or 'nan' in text or 'inf' in text:
        return 'a non-finite number (NaN or inf) appeared'
    if 'singular' in text:
        return 'a matrix is singular'
    return 'no finite solution was found'


def is_numeric_failure(exc: BaseException) -> bool:
    """Return whether exc is a numerical failure (not a validation message of ours).

    A RuntimeWarning turned into an error, ArithmeticError, numpy's LinAlgError, and a ValueError
    raised inside numpy or scipy ("array must not contain infs or NaNs", "Failed to find a
    finite solution", "Hamiltonian pencil ...") are; a ValueError raised by this package's
    own validation is not.
    """
    if isinstance(exc, (RuntimeWarning, ArithmeticError, np.linalg.LinAlgError)):
        return True
    return isinstance(exc, ValueError) and _raised_in(exc, _NUMERIC_PACKAGES)


@contextmanager
def numeric_guard(options: Sequence[str], what: str) -> Iterator[None]:
    """Turn warnings and numerical failures inside the block into one-line `CliError`s.

    Inside the block every RuntimeWarning is an error (numpy's `overflow`, `invalid value`,
    scipy's LinAlgWarning; other warnings are left alone); a numerical failure (see
    `is_numeric_failure`) becomes `CliError(options, '<what> failed numerically (<kind>)
    ...')` without the library text. Other exceptions (the package's own validation
    errors) pass unchanged.

    Args:
        options: the options to name, most likely first (e.g. `blame(args, [...])`).
        what: what was being computed, for the message ('the LQR design').

    Raises:
        CliError: on a numerical failure.
    """
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)  # numpy's and scipy's LinAlgWarning
        try:
            yield
        except (RuntimeWarning, ArithmeticError, ValueError) as exc:
            if not is_numeric_failure(exc):
                raise
            names = ', '.join(options)
            msg = (f'{what} failed numerically ({_kind(exc)}) for these values; they are '
                   'outside what the model can be solved for: use values nearer the defaults')
            raise CliError(names, msg) from None
