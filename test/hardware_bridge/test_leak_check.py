"""The conftest leak check itself: a test leaving a python-can bus open fails."""

from __future__ import annotations

from pathlib import Path

import can

pytest_plugins = ['pytester']

CONFTEST = Path(__file__).resolve().parents[1] / 'conftest.py'


def test_leaking_test_fails_and_clean_test_passes(pytester) -> None:
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(
        """
        import can
        import pytest

        def test_leaks():
            can.Bus(interface='virtual', channel='leak-check-a')

        def test_clean():
            with can.Bus(interface='virtual', channel='leak-check-b'):
                pass

        @pytest.mark.allow_open_bus
        def test_allowed():
            can.Bus(interface='virtual', channel='leak-check-c')
        """
    )
    result = pytester.runpytest_inprocess('-p', 'no:cacheprovider')
    result.assert_outcomes(passed=3, errors=1)
    result.stdout.fnmatch_lines(['*test left 1 python-can bus(es) open: VirtualBus*'])


def test_closed_bus_is_not_a_leak() -> None:
    bus = can.Bus(interface='virtual', channel='leak-check-d')
    bus.shutdown()
