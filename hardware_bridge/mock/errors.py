"""Errors raised by the mock hardware, and the check of a YAML section's keys."""

from __future__ import annotations

from collections.abc import Collection, Mapping


class MockConfigError(ValueError):
    """A mock hardware parameter, scenario or fault is missing, unknown or out of range."""


def check_section(where: str, data: object, known: Collection[str]) -> Mapping[str, object]:
    """Return `data` if it is a mapping whose keys are all in `known`.

    Raises:
        MockConfigError: not a mapping, or unknown keys (named, with the known ones).
    """
    if not isinstance(data, Mapping):
        msg = f'{where} must be a mapping, got {data!r}'
        raise MockConfigError(msg)
    extra = sorted(set(data) - set(known))
    if extra:
        msg = f'{where}: unknown key(s) {extra} (known: {sorted(known)})'
        raise MockConfigError(msg)
    return data
