"""Reusable pieces of the `biped-balance` subcommands: parser, input types, path checks, JSON."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

#: Where the options the user typed are recorded on the parsed namespace (see `given`).
GIVEN_ATTR = '_given_options'

#: An argument that starts like a (list of) negative number(s) is a value, not an option:
#: '-1', '-.5', '-1e-3', '-1,1,1', '-inf', '-nan'.
_NEGATIVE_VALUE_RE = re.compile(r'^-(?:\d|\.\d|inf(?:inity)?(?:,|$)|nan(?:,|$))', re.IGNORECASE)


#: argparse's error text for one option: 'argument -o/--out: reason'.
_ARGUMENT_RE = re.compile(r'^argument (-[^:\s]*): (.*)$')


class CliError(Exception):
    """Bad command-line input: reported as one line on stderr, exit status 2.

    Args:
        option: the option at fault as the user typed it ('--body-mass'); '' if none.
        reason: why, in the user's terms (no library text, no traceback).
    """

    def __init__(self, option: str, reason: str) -> None:
        self.option = option
        self.reason = reason
        super().__init__(f'{option}: {reason}' if option else reason)


@dataclass(frozen=True)
class Command:
    """One subcommand of the `biped-balance` CLI.

    Attributes:
        name: the subcommand ('simulate', 'run').
        help: its one-line help in the command list.
        add_arguments: adds its options to the subparser it is given.
        run: runs it on the parsed namespace and returns the exit status.
        description: the longer text of its own --help ('' = `help`).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str = ''


class _GivenStore(argparse._StoreAction):
    """The default 'store' action, which also records that the option was typed."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)
        if self.option_strings:
            canonical = max(self.option_strings, key=len)  # not an abbreviation
            recorded = set(getattr(namespace, GIVEN_ATTR, ()))
            recorded.add(canonical)
            setattr(namespace, GIVEN_ATTR, frozenset(recorded))


class Parser(argparse.ArgumentParser):
    """ArgumentParser for the CLI and its subcommands.

    Differences from argparse: an error is a `CliError` (one line, exit 2, no usage dump);
    a value that starts like a negative number or number list ('-1,1,1', '-1e-3') is a
    value, so `--opt -1,1,1` works as well as `--opt=-1,1,1`; the options the user typed
    are recorded (see `given`). Create subparsers with `parser_class=Parser`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # argparse's own matcher only knows '-1' and '-1.5'; it reads '-1e-3' or '-1,1,1'
        # as an unknown option and reports the option before it as missing its argument.
        self._negative_number_matcher = _NEGATIVE_VALUE_RE
        self.register('action', None, _GivenStore)
        self.register('action', 'store', _GivenStore)

    def error(self, message: str) -> NoReturn:
        """Raise a one-line `CliError` instead of printing usage and exiting.

        argparse's 'argument -o/--out: reason' becomes `CliError('--out', 'reason')`, so
        every message reads '--out: reason'.
        """
        line = message.splitlines()[0] if message else 'bad arguments'
        match = _ARGUMENT_RE.match(line)
        if match is not None:
            raise CliError(match.group(1).split('/')[-1], match.group(2))
        raise CliError('', line)


def given(args: argparse.Namespace) -> frozenset[str]:
    """Return the options the user typed on the command line (full names, '--body-mass').

    Args:
        args: a namespace parsed by a `Parser`.

    Returns:
        The typed options; defaults are not in it, even when equal to a typed value.
    """
    return frozenset(getattr(args, GIVEN_ATTR, frozenset()))


def blame(args: argparse.Namespace, candidates: Sequence[str]) -> list[str]:
    """Return the candidate options the user typed, or all candidates if none was typed.

    Args:
        args: the parsed namespace.
        candidates: the options that can cause the error, most likely first.

    Returns:
        The options an error message should name.
    """
    typed = given(args)
    named = [c for c in candidates if c in typed]
    return named or list(candidates)


def _shown(text: str, limit: int = 40) -> str:
    """The text quoted for a message, cut to `limit` characters."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + '...'


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        msg = f'{_shown(text)} is not a number'
        raise argparse.ArgumentTypeError(msg) from None
    if not math.isfinite(value):
        msg = f'{_shown(text)} is not finite'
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


def config_name(text: str) -> str:
    """Argparse type for a config file option: the name exactly as typed (never a Path).

    `Path('./x.yaml')` is `x.yaml`, a bare name that `find_config_file` would look up in the
    config directories instead of the current one; keep the string and resolve it with
    `config_path`.

    Raises:
        argparse.ArgumentTypeError: the name is empty.
    """
    if not text.strip():
        msg = 'empty file name'
        raise argparse.ArgumentTypeError(msg)
    return text


def config_path(option: str, name: str) -> Path:
    """Resolve a config file option to an existing file, naming the option if not found.

    A name with a directory part ('./x.yaml', 'a/x.yaml', '/abs/x.yaml') is used as given;
    a bare name ('x.yaml') is looked up in the config directories.

    Args:
        option: the option, as the message names it ('--scenario-file').
        name: the value as typed (see `config_name`).

    Returns:
        The existing file, as an absolute path.

    Raises:
        CliError: not found (the message lists where it was looked for).
    """
    from hardware_bridge.codec.params import ConfigError, find_config_file

    if not name.strip():
        raise CliError(option, 'empty file name')
    try:
        return find_config_file(name).absolute()
    except ConfigError as exc:
        raise CliError(option, str(exc)) from None


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # e.g. ENAMETOOLONG, which Path.exists does not swallow
        return False


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not _exists(probe) and probe != probe.parent:
        probe = probe.parent
    return probe


def _check_creatable(option: str, shown: str, path: Path) -> None:
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        msg = f'cannot create {shown}: {base} is a file, not a directory'
        raise CliError(option, msg)
    if not os.access(base, os.W_OK | os.X_OK):
        msg = f'cannot create {shown}: directory {base} is not writable'
        raise CliError(option, msg)


def _non_empty(option: str, value: str | os.PathLike[str]) -> Path:
    text = os.fspath(value)
    if not text.strip():
        msg = "empty path: give a name ('.' for the current directory)"
        raise CliError(option, msg)
    path = Path(text)
    base = _nearest_existing(path.absolute())
    try:
        name_max = os.pathconf(base if base.is_dir() else base.parent, 'PC_NAME_MAX')
    except (OSError, ValueError, AttributeError):  # not POSIX, or unknown
        name_max = 255
    for part in path.parts:
        if len(os.fsencode(part)) > name_max:
            msg = f'the name {_shown(part)} is longer than a file name may be ({name_max} bytes)'
            raise CliError(option, msg)
    return path


def check_output_dir(option: str, value: str | os.PathLike[str], *, new: bool = False) -> Path:
    """Check, before any work, that an output directory can be written; create nothing.

    Args:
        option: the option, as the message names it ('--out').
        value: the path as typed; '' is refused (it would mean the current directory).
        new: the directory must not exist yet (a rosbag2 bag directory).

    Returns:
        The directory as a Path: an existing writable directory, or a creatable one.

    Raises:
        CliError: empty, an existing file, exists with `new`, or not writable/creatable.
    """
    path = _non_empty(option, value)
    if path.exists():
        if not path.is_dir():
            msg = f'{path} exists and is not a directory'
            raise CliError(option, msg)
        if new:
            msg = f'{path} exists already (give a new directory; nothing is overwritten)'
            raise CliError(option, msg)
        if not os.access(path, os.W_OK | os.X_OK):
            msg = f'directory {path} is not writable'
            raise CliError(option, msg)
        return path
    _check_creatable(option, str(path), path)
    return path


def check_output_file(option: str, value: str | os.PathLike[str], *,
                      suffixes: Sequence[str] = ()) -> Path:
    """Check, before any work, that an output file can be written; create nothing.

    The file's directory must exist (it is not created); an existing file is overwritten.

    Args:
        option: the option, as the message names it ('--csv').
        value: the path as typed; '' is refused.
        suffixes: allowed suffixes, lower case with the dot ('.png'); empty = any.

    Returns:
        The file as a Path.

    Raises:
        CliError: empty, '-', a directory, a wrong suffix, a missing or unwritable directory.
    """
    path = _non_empty(option, value)
    if os.fspath(value).strip() == '-':
        msg = "'-' (standard output) is not supported: give a file name"
        raise CliError(option, msg)
    if path.is_dir() or os.fspath(value).endswith(('/', os.sep)):
        msg = f'{path} is a directory, not a file'
        raise CliError(option, msg)
    if suffixes and path.suffix.lower() not in suffixes:
        msg = f'{path}: the file name must end in {" or ".join(suffixes)}'
        raise CliError(option, msg)
    parent = path.absolute().parent
    if not parent.exists():
        base = _nearest_existing(parent)
        reason = 'is a file' if not base.is_dir() else 'does not exist'
        shown = base if not base.is_dir() else path.parent
        msg = f'cannot write {path}: {shown} {reason}'
        raise CliError(option, msg)
    if not parent.is_dir():
        msg = f'cannot write {path}: {path.parent} is a file, not a directory'
        raise CliError(option, msg)
    if path.exists() and not os.access(path, os.W_OK):
        msg = f'cannot write {path}: the file is not writable'
        raise CliError(option, msg)
    if not path.exists() and not os.access(parent, os.W_OK | os.X_OK):
        msg = f'cannot write {path}: directory {path.parent} is not writable'
        raise CliError(option, msg)
    return path


def json_safe(obj: Any) -> tuple[Any, dict[str, str]]:
    """Return a strict-JSON copy of obj and where its non-finite numbers were.

    numpy scalars and arrays become Python numbers and lists, tuples become lists, and a
    NaN or an infinity becomes null; the second result maps its path ('tau_f_eq',
    'figures.0.curves.2.gain_margin') to what it was: 'nan', 'inf' or '-inf'.

    Args:
        obj: numbers, strings, bools, None, numpy values, nested dicts/lists/tuples of them.

    Returns:
        (the JSON-safe copy, {path: 'nan' | 'inf' | '-inf'}).
    """
    found: dict[str, str] = {}

    def walk(value: Any, path: str) -> Any:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            found[path] = 'nan' if math.isnan(value) else ('inf' if value > 0 else '-inf')
            return None
        if isinstance(value, dict):
            return {k: walk(v, f'{path}.{k}' if path else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [walk(v, f'{path}.{i}' if path else str(i)) for i, v in enumerate(value)]
        return value

    return walk(obj, ''), found


#: The key `json_dumps` adds to a top-level object: {path: 'nan' | 'inf' | '-inf'}.
NON_FINITE_KEY = 'non_finite'


def check_distinct(paths: dict[str, Path | None]) -> None:
    """Refuse two output options that name the same file (the second would overwrite it).

    Args:
        paths: option -> checked path (None = not given).

    Raises:
        CliError: naming the later option and the earlier one.
    """
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen:
            msg = f'{path} is also the {seen[key]} output; give another name'
            raise CliError(option, msg)
        seen[key] = option


def json_dumps(obj: dict[str, Any], **kwargs: Any) -> str:
    """Serialise a result object as strict JSON: non-finite numbers are null, and why.

    The object gains a key `non_finite` ({} when every number is finite) mapping each null
    that stands for a non-finite number to 'nan', 'inf' or '-inf' (see `json_safe`).

    Args:
        obj: the result object (a dict; it must not have a `non_finite` key already).
        **kwargs: passed to json.dumps (indent, ...).

    Returns:
        The JSON text (never NaN or Infinity, which strict JSON parsers refuse).
    """
    if NON_FINITE_KEY in obj:
        msg = f'the result already has a {NON_FINITE_KEY!r} key'
        raise ValueError(msg)
    safe, found = json_safe(obj)
    safe[NON_FINITE_KEY] = found
    return json.dumps(safe, allow_nan=False, **kwargs)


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
