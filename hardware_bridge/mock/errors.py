"""Errors raised by the mock hardware."""

from __future__ import annotations


class MockConfigError(ValueError):
    """A mock hardware parameter, scenario or fault is missing, unknown or out of range."""
