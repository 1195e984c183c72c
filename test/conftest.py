"""Shared pytest fixtures: python-can leak check; the ROS 2 test environment (DDS on loopback)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
from hypothesis import settings

# -- ROS 2: set before any test module imports rclpy (conftest files are imported first) ----
#: The loopback-only Fast DDS profile every rclpy test (and its subprocesses) uses.
DDS_PROFILE = Path(__file__).resolve().parents[1] / 'config' / 'fastdds_localhost.xml'
#: Set to pin the test session's ROS_DOMAIN_ID (0..101); default 1 + pid % 100.
DOMAIN_ENV = 'BIPED_BALANCE_TEST_DOMAIN_ID'


def _truthy(value: str | None) -> bool:
    return (value or '').strip().lower() in ('1', 'true', 'yes', 'on')


def _session_domain_id() -> str:
    """The session's private domain: 1..100 from the pid (0, the default domain, never)."""
    pinned = os.environ.get(DOMAIN_ENV)
    if pinned:
        if not pinned.isdigit() or not 0 <= int(pinned) <= 101:
            msg = f'{DOMAIN_ENV}={pinned!r}: expected an integer in 0..101'
            raise pytest.UsageError(msg)
        return pinned
    return str(1 + os.getpid() % 100)


if 'rclpy' in sys.modules:  # too late: Fast DDS may have read another profile already
    raise pytest.UsageError('rclpy was imported before test/conftest.py set the DDS '
                            'environment (FASTRTPS_DEFAULT_PROFILES_FILE, ROS_DOMAIN_ID)')
ROS_TEST_ENV = {
    'FASTRTPS_DEFAULT_PROFILES_FILE': str(DDS_PROFILE),
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    'ROS_DOMAIN_ID': _session_domain_id(),
    'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
}
os.environ.update(ROS_TEST_ENV)
os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; the range above replaces it
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)  # ament_index_python in a venv


def check_ros_environment() -> None:
    """Fail loudly unless the DDS environment of this session is in place."""
    problems = [f'{k}={os.environ.get(k)!r} (expected {v!r})'
                for k, v in ROS_TEST_ENV.items() if os.environ.get(k) != v]
    if not DDS_PROFILE.is_file():
        problems.append(f'the DDS profile {DDS_PROFILE} is missing')
    if problems:
        pytest.fail('ROS 2 test environment broken: ' + '; '.join(problems), pytrace=False)


def import_rclpy():
    """Import rclpy for a node test: skip without it, but fail under CI (no ROS test skips)."""
    check_ros_environment()
    try:
        import rclpy
    except ImportError as exc:
        if _truthy(os.environ.get('CI')):
            pytest.fail(f'CI=true but rclpy cannot be imported ({exc}): install .[ros,test]',
                        pytrace=False)
        pytest.skip(f'rclpy not installed ({exc}); pip install -e ".[ros]"')
    return rclpy


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Check the session's DDS environment (and rclpy) before a node test; yield it."""
    import_rclpy()
    return dict(ROS_TEST_ENV)


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh rclpy context for one test (no rclpy signal handlers), shut down after."""
    rclpy = import_rclpy()
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    if ctx.ok():
        rclpy.shutdown(context=ctx)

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
    """Register the markers."""
    config.addinivalue_line('markers', 'allow_open_bus: do not fail on python-can buses left open')
    config.addinivalue_line('markers', 'ros: needs rclpy (skips without it, fails under CI)')


@pytest.fixture(autouse=True)
def _ros_environment_guard(request: pytest.FixtureRequest) -> None:
    """Every test under a `nodes/` folder (or marked `ros`) checks the DDS environment first."""
    path = str(getattr(request.node, 'path', ''))
    if f'{os.sep}nodes{os.sep}' in path or request.node.get_closest_marker('ros'):
        import_rclpy()
