"""Shared pytest fixtures: python-can leak check; the ROS 2 test environment (DDS on loopback)."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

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


ROS_TEST_ENV = {
    'FASTRTPS_DEFAULT_PROFILES_FILE': str(DDS_PROFILE),
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    'ROS_DOMAIN_ID': _session_domain_id(),
    'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
}
if DDS_PROFILE.is_file() and any(os.environ.get(k) != v for k, v in ROS_TEST_ENV.items()):
    # (a copy of this file outside the repository, e.g. pytester's, leaves it alone)
    if 'rclpy' in sys.modules:  # too late: Fast DDS may have read another profile already
        raise pytest.UsageError('rclpy was imported before test/conftest.py set the DDS '
                                'environment (FASTRTPS_DEFAULT_PROFILES_FILE, ROS_DOMAIN_ID)')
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


def _context() -> Iterator[object]:
    """A fresh rclpy context (no rclpy signal handlers), shut down after."""
    rclpy = import_rclpy()
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    if ctx.ok():
        rclpy.shutdown(context=ctx)


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A fresh rclpy context for one test."""
    yield from _context()


@pytest.fixture(scope='module')
def module_ros_context() -> Iterator[object]:
    """A fresh rclpy context shared by the tests of one module."""
    yield from _context()


@contextlib.contextmanager
def _spinning(context, nodes, executor: str = 'events') -> Iterator[None]:
    from biped_common.nodes.executors import ExecutorThread, make_executor

    ex = make_executor(executor, context)
    for n in nodes:
        ex.add_node(n)
    runner = ExecutorThread(ex).start()
    try:
        yield
    finally:
        runner.stop()
        for n in nodes:
            n.destroy_node()


@pytest.fixture(scope='session')
def ros_spinning():
    """A context manager factory: spin nodes in a thread, destroy them after.

    Use: `with ros_spinning(context, nodes, executor='events'): ...`.
    """
    return _spinning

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


#: How long a probe waits for a service or its answer, s: generous, so that a loaded
#: machine (two copies of the node tests beside four CPU hogs on 2 cores) makes a call
#: slower, never a failure; a service that never answers still fails the test.
SERVICE_TIMEOUT_S = 60.0


class RosProbe:
    """A test node that records every topic of the table and calls services / parameters.

    Messages are kept as (receive monotonic time, message) per topic; the suite's executor
    thread (or the probe's own) spins it.
    """

    def __init__(self, context, namespace: str = '', keep: int = 1500) -> None:
        import threading

        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from biped_common.messages import TOPICS, ros_types

        self.node = Node('test_probe', context=context, namespace=namespace or None)
        self.types = ros_types()
        self.lock = threading.Lock()
        import collections

        # Bounded: a long list of messages makes the garbage collector's full passes slow,
        # and a GC pause stalls every thread of the process (the suite's cycle too).
        self.messages: dict[str, collections.deque] = {
            t.name: collections.deque(maxlen=keep) for t in TOPICS}
        self.classes = {}
        for spec in TOPICS:
            cls = self.classes[spec.name] = getattr(self.types, spec.msgtype.rsplit('/', 1)[1])
            latched = spec.name in ('balance/state', 'run_info')
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            # raw: serialised bytes are kept (not tracked by the garbage collector, whose
            # full passes over many message objects stall the suite's cycle in-process)
            self.node.create_subscription(cls, spec.name,
                                          lambda m, n=spec.name: self._record(n, m), qos,
                                          raw=True)

    def _record(self, name: str, data: bytes) -> None:
        import time

        with self.lock:
            self.messages[name].append((time.monotonic(), data))

    def _msg(self, name: str, data: bytes):
        from rclpy.serialization import deserialize_message

        return deserialize_message(data, self.classes[name])

    def count(self, name: str) -> int:
        with self.lock:
            return len(self.messages[name])

    def since(self, name: str, t0: float) -> list:
        with self.lock:
            raw = [m for t, m in self.messages[name] if t >= t0]
        return [self._msg(name, m) for m in raw]

    def last(self, name: str):
        with self.lock:
            raw = self.messages[name][-1][1] if self.messages[name] else None
        return None if raw is None else self._msg(name, raw)

    def wait_for(self, predicate, timeout_s: float, poll_s: float = 0.05) -> bool:
        """Poll `predicate()` until true or the timeout (returns the last value)."""
        import time

        end = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value or time.monotonic() > end:
                return value
            time.sleep(poll_s)

    def call(self, srv_type, name: str, request=None, timeout_s: float = SERVICE_TIMEOUT_S):
        """Call a service through the graph and return its response (fails on a timeout)."""
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout_s), f'no service {name}'
            future = client.call_async(request if request is not None else srv_type.Request())
            assert self.wait_for(future.done, timeout_s), f'{name} did not answer'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def trigger(self, name: str, timeout_s: float = SERVICE_TIMEOUT_S):
        from std_srvs.srv import Trigger

        return self.call(Trigger, name, timeout_s=timeout_s)

    def set_parameters(self, node_name: str, params: dict,
                       timeout_s: float = SERVICE_TIMEOUT_S) -> list:
        """Set parameters of a remote node through its parameter service; the results."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        clients = self.__dict__.setdefault('_param_clients', {})
        if node_name not in clients:
            clients[node_name] = AsyncParameterClient(self.node, node_name)
        client = clients[node_name]
        assert client.wait_for_services(timeout_sec=timeout_s), f'no {node_name} params'
        future = client.set_parameters([Parameter(k, value=v) for k, v in params.items()])
        assert self.wait_for(future.done, timeout_s), f'{node_name}: no answer'
        return list(future.result().results)

    def diagnostics(self, status_suffix: str, since: float = 0.0) -> list[dict]:
        """The values (as a dict, plus 'level' and 'message') of matching statuses."""
        from biped_common.messages import read_diagnostics

        out = []
        for msg in self.since('/diagnostics', since):
            for s in read_diagnostics(msg)[1]:
                if s.name.endswith(status_suffix):
                    out.append({**dict(s.values), 'level': s.level, 'message': s.message})
        return out


@pytest.fixture(scope='session')
def ros_probe_class() -> type[RosProbe]:
    """The RosProbe class (a test node recording every topic of the table)."""
    return RosProbe


@pytest.fixture(scope='session')
def ros_loop() -> ModuleType:
    """bench/ros_loop.py as a module: the graph runner and figures the benchmark uses too."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / 'bench' / 'ros_loop.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_ros_loop', path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


# -- the bridge file of the tests of two-process cycles (the suite, the standalone bridge) --


def tolerant_bridge_file(tmp_path: Path) -> Path:
    """The shipped bridge file without its counter-conflict fault (stalls of a loaded CI).

    A stall of the cycle longer than `max_counter_gap` periods is one counter reject per
    board; four in 16 cycles read as a second sender on the bus (a fault), which a CI
    machine at load 8 on 2 cores does produce. What these tests judge is the face.
    """
    import re

    repo = Path(__file__).resolve().parents[1]
    text = (repo / 'config' / 'hardware_bridge.yaml').read_text()
    text = text.replace('dbc_file: biped_io_fd.dbc',
                        f'dbc_file: {repo / "config" / "biped_io_fd.dbc"}')
    for key, value in (('counter_conflict_rejects', 1000),
                       ('counter_conflict_window_cycles', 1000)):
        text, n = re.subn(rf'{key}: \d+', f'{key}: {value}', text)
        assert n == 1, key
    path = tmp_path / 'hardware_bridge.yaml'
    path.write_text(text)
    return path


@pytest.fixture(scope='module')
def tolerant_bridge(tmp_path_factory) -> Path:
    """`tolerant_bridge_file` in a directory of the module."""
    return tolerant_bridge_file(tmp_path_factory.mktemp('bridge'))
