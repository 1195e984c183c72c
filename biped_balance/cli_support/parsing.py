"""The subcommands' parser: one-line `CliError`s, the options a user gave, the `Command` record."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

#: The command's name, in its usage and in every message it prints.
PROG = 'biped-balance'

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


def shown(text: str, limit: int = 40) -> str:
    """The text quoted for a message, cut to `limit` characters."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + '...'
