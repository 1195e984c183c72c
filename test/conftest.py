"""Shared pytest fixtures: a python-can leak check that fails any test leaving a bus open."""

from __future__ import annotations

from collections.abc import Iterator

import can
import pytest
from hypothesis import settings

# Property tests check behaviour, not speed: no per-example deadline (a loaded CI machine
# would otherwise fail them at random).
settings.register_profile('biped_balance', deadline=None)
settings.load_profile('biped_balance')


@pytest.fixture(autouse=True)
def can_bus_leak_check(
    request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> Iterator[list[can.BusABC]]:
    """Fail the test if it leaves a python-can bus open (and close it for the next test).

    While the test runs, every `can.BusABC` created is recorded (a strong reference, so a
    bus dropped without `shutdown()` is caught too); at teardown any bus not shut down is
    closed and the test errors, naming the buses. Buses made by wider-scoped fixtures are
    not tracked. Opt out with `@pytest.mark.allow_open_bus`. Yields the list of buses.
    """
    created: list[can.BusABC] = []
    original_init = can.BusABC.__init__

    def tracking_init(self, *args, **kwargs) -> None:
        original_init(self, *args, **kwargs)
        created.append(self)

    monkeypatch.setattr(can.BusABC, '__init__', tracking_init)
    yield created
    monkeypatch.undo()
    leaked = [b for b in created if not b._is_shutdown]
    created.clear()
    for bus in leaked:
        bus.shutdown()
    if leaked and request.node.get_closest_marker('allow_open_bus') is None:
        names = ', '.join(f'{type(b).__name__}({b.channel_info})' for b in leaked)
        pytest.fail(f'test left {len(leaked)} python-can bus(es) open: {names}', pytrace=False)


def pytest_configure(config: pytest.Config) -> None:
    """Register the opt-out marker."""
    config.addinivalue_line('markers', 'allow_open_bus: do not fail on python-can buses left open')
