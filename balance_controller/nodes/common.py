"""Shared pieces of the rclpy adapters: DDS set-up, signals, executor, hand-off, cycle, stats."""

from __future__ import annotations

import collections
import contextlib
import math
import os
import select
import signal
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions

from biped_common.config_files import shipped_config
from biped_common.messages import (
    DIAG_ERROR,
    DIAG_OK,
    DIAG_WARN,
    TOPIC_BY_NAME,
    DiagnosticData,
    diagnostic_array,
    ros_types,
)
from biped_common.realtime import (  # noqa: F401 (re-exported: the adapters' names)
    CPU_LATENCY_DEVICE,
    DeadlineLoop,
    WindowStats,
    freeze_heap,
    hold_cpu_latency,
    loop_values,
    try_realtime,
)

#: The Fast DDS profile that keeps DDS on loopback (config/fastdds_localhost.xml).
DDS_PROFILE_NAME: Final = 'fastdds_localhost.xml'

#: QoS of the 1 kHz streams: the latest samples matter, a slow reader must not stall them.
SENSOR_QOS: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                               reliability=ReliabilityPolicy.RELIABLE)
#: QoS of the control path's subscriptions (balance, cop_estimator, the bridge's commands):
#: act on the newest sample only (a reader that fell behind skips the stale ones instead of
#: working through a queue, each answer older than the last) and ask no retransmission.
#: Matches the RELIABLE publishers of SENSOR_QOS (a BEST_EFFORT reader of a RELIABLE writer
#: is compatible; the writers stay RELIABLE for `ros2 bag record` and remote tools).
CONTROL_QOS: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                reliability=ReliabilityPolicy.BEST_EFFORT)
#: QoS of balance/state and run_info: a late joiner gets the last messages.
LATCHED_QOS: Final = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Lease of the liveliness the state topics (balance/state, hardware_bridge/state) offer, s:
#: a monitor subscribing with `SubscriptionEventCallbacks(liveliness=...)` and a finite
#: lease sees the publisher's alive_count drop to 0 at most this long after its process
#: died (SIGKILL included).
STATE_LEASE_S: Final = 1.0


def state_qos() -> QoSProfile:
    """QoS of the state topics: latched (TRANSIENT_LOCAL, RELIABLE, last 20) and alive.

    Liveliness AUTOMATIC with a lease of `STATE_LEASE_S`: the middleware asserts it while
    the process runs. A subscriber with the default QoS (no lease) is still compatible.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=STATE_LEASE_S))


#: Executors the nodes accept for their `executor` parameter.
EXECUTORS: Final = ('events', 'single')


# -- environment, init, signals, executor ----------------------------------------------------


def dds_environment() -> dict[str, str]:
    """The environment variables that decide where DDS traffic goes ('' when unset)."""
    keys = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
            'ROS_LOCALHOST_ONLY', 'RMW_IMPLEMENTATION')
    return {k: os.environ.get(k, '') for k in keys}


def log_dds_environment(node: Node) -> None:
    """Log where DDS traffic may go; warn when the graph is not confined to this host."""
    env = dds_environment()
    text = ', '.join(f'{k}={v or "<unset>"}' for k, v in env.items())
    if env['ROS_AUTOMATIC_DISCOVERY_RANGE'] != 'LOCALHOST' or not env[
            'FASTRTPS_DEFAULT_PROFILES_FILE']:
        node.get_logger().warning(
            f'DDS is not confined to this host ({text}); for a private graph set '
            f'FASTRTPS_DEFAULT_PROFILES_FILE={shipped_config(DDS_PROFILE_NAME)} '
            'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID (docs/ros.md)')
    else:
        node.get_logger().info(f'DDS: {text}')


def init_context(args: Sequence[str] | None = None,
                 context: rclpy.context.Context | None = None) -> rclpy.context.Context:
    """rclpy.init without rclpy's signal handlers (ours stop the cycle first).

    Args:
        args: command-line arguments (with --ros-args); None for sys.argv.
        context: a context to initialise; None for the default one.

    Returns:
        The initialised context.
    """
    ctx = rclpy.get_default_context() if context is None else context
    rclpy.init(args=None if args is None else list(args), context=ctx,
               signal_handler_options=SignalHandlerOptions.NO)
    return ctx


class StopSignals:
    """SIGINT / SIGTERM set an event instead of raising (the main thread then shuts down).

    Use as a context manager in the main thread; the previous handlers are restored.

    Attributes:
        event: set by the first signal.
        received: the signals received, in order.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.received: list[int] = []
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, _frame: object) -> None:
        self.received.append(signum)
        self.event.set()

    def __enter__(self) -> StopSignals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def make_executor(kind: str, context: rclpy.context.Context) -> Any:
    """An executor of `kind` ('events': rclpy.experimental.EventsExecutor, 'single').

    Raises:
        ValueError: an unknown kind.
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    msg = f'executor must be one of {EXECUTORS}, got {kind!r}'
    raise ValueError(msg)


class ExecutorThread:
    """Spins an executor (`spin_once` with a short timeout) in a daemon thread until `stop()`.

    `spin_once` rather than `spin`: EventsExecutor.shutdown() waits for a `spin()` that
    only ends with the context, so the thread checks its own stop flag instead.

    Args:
        executor: the executor (nodes already added).
        poll_s: spin_once timeout, s (how fast `stop()` is noticed).
    """

    def __init__(self, executor: Any, poll_s: float = 0.05) -> None:
        self.executor = executor
        self.poll_s = poll_s
        self.error = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='ros-executor', daemon=True)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=self.poll_s)
        except Exception as exc:  # report, never a traceback at exit
            self.error = f'{type(exc).__name__}: {exc}'

    def start(self) -> ExecutorThread:
        """Start spinning."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop spinning, join the thread, shut the executor down."""
        self._stop.set()
        self._thread.join(timeout_s)
        try:
            self.executor.shutdown()
        except Exception as exc:  # an executor already shut down by the context
            self.error = self.error or f'shutdown: {exc}'


# -- hand-off, requests, timing --------------------------------------------------------------


class HandOff:
    """Bounded FIFO from the cycle thread to a publisher: `put` never blocks.

    A full queue drops the new item and counts it. deque append/popleft are atomic, so
    no lock is taken on either side. Each `put` also signals a non-blocking Linux eventfd
    the consumer sleeps on (`wait`): the publisher runs right after the cycle that handed
    it work, in the cycle's idle time, instead of waking on a poll of its own at any
    point of the period (measured here: cycle-start error p50 103 -> 12 µs in composed
    mode). Without eventfd (not Linux) `wait` polls every millisecond.

    Args:
        capacity: items held at most.
    """

    def __init__(self, capacity: int = 256) -> None:
        if capacity < 1:
            msg = f'hand-off capacity must be >= 1, got {capacity}'
            raise ValueError(msg)
        self.capacity = capacity
        self._q: collections.deque[Any] = collections.deque()
        self.dropped = 0
        self.put_count = 0
        self._fd: int | None = None
        if hasattr(os, 'eventfd'):
            self._fd = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
            # closed with the queue, when no producer can write to it any more
            weakref.finalize(self, os.close, self._fd)

    def put(self, item: Any) -> bool:
        """Queue `item` and wake the consumer; False (and counted in `dropped`) when full."""
        if len(self._q) >= self.capacity:
            self.dropped += 1
            return False
        self._q.append(item)
        self.put_count += 1
        self.wake()
        return True

    def wake(self) -> None:
        """Wake a consumer blocked in `wait` (never blocks: a full counter is already set)."""
        if self._fd is not None:
            with contextlib.suppress(BlockingIOError):  # the counter at its maximum
                os.eventfd_write(self._fd, 1)

    def wait(self, timeout_s: float) -> bool:
        """Sleep (the GIL released) until a `put` / `wake` or `timeout_s`; True when woken."""
        fd = self._fd
        if fd is None:
            time.sleep(min(timeout_s, 0.001))
            return bool(self._q)
        try:
            ready = select.select([fd], [], [], timeout_s)[0]
            if ready:
                os.eventfd_read(fd)
        except BlockingIOError:  # another consumer took the count
            return bool(self._q)
        return bool(ready)

    def drain(self, limit: int | None = None) -> list[Any]:
        """Take the queued items (at most `limit`), oldest first."""
        out = []
        q = self._q
        n = len(q) if limit is None else min(limit, len(q))
        for _ in range(n):
            out.append(q.popleft())
        return out

    def __len__(self) -> int:
        return len(self._q)


class Drainer:
    """A thread that hands the items of a `HandOff` to `consume`, woken by each `put`.

    The cycle side only appends and signals an eventfd (`HandOff.put`): no lock.

    Args:
        handoff: the queue.
        consume: called with each item; an exception is counted, never raised.
        poll_s: longest sleep between checks of the queue and the stop flag, s.
        name: thread name.
    """

    def __init__(self, handoff: HandOff, consume: Callable[[Any], object],
                 poll_s: float = 0.05, name: str = 'publisher') -> None:
        self.handoff = handoff
        self.consume = consume
        self.poll_s = poll_s
        self.errors = 0
        self.last_error = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            items = self.handoff.drain()
            if not items:
                self.handoff.wait(self.poll_s)
                continue
            self._consume(items)
        self._consume(self.handoff.drain())  # the last items (e.g. the final state)

    def _consume(self, items: list[Any]) -> None:
        for item in items:
            try:
                self.consume(item)
            except Exception as exc:  # a publish on a shut-down context, a bad message
                self.errors += 1
                self.last_error = f'{type(exc).__name__}: {exc}'

    def start(self) -> Drainer:
        """Start the thread."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Consume what is queued, then stop."""
        self._stop.set()
        self.handoff.wake()
        self._thread.join(timeout_s)


class CoreGate:
    """Runs calls on a core in the thread that owns it (the cycle thread), from any thread.

    A service or parameter callback calls `call(fn)`: while a cycle thread is attached the
    call is queued, run by that thread at the start of its next cycle (`run_pending`), and
    its result returned (or its exception re-raised); without one it runs at once.

    Args:
        timeout_s: how long `call` waits for the cycle thread.
    """

    def __init__(self, timeout_s: float = 2.0) -> None:
        self.timeout_s = timeout_s
        self.attached = False
        self._q: collections.deque[tuple[Callable[[], Any], threading.Event, list]] = (
            collections.deque())

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run `fn()` in the core's thread and return its result.

        Raises:
            TimeoutError: the cycle thread did not run it within `timeout_s`.
        """
        if not self.attached:
            return fn()
        done = threading.Event()
        box: list = []
        self._q.append((fn, done, box))
        if not done.wait(self.timeout_s):
            msg = f'the cycle thread did not answer within {self.timeout_s} s'
            raise TimeoutError(msg)
        ok, value = box[0]
        if not ok:
            raise value
        return value

    def run_pending(self) -> None:
        """Run the queued calls (the cycle thread, at a cycle start)."""
        q = self._q
        while q:
            fn, done, box = q.popleft()
            try:
                box.append((True, fn()))
            except Exception as exc:  # handed back to the caller
                box.append((False, exc))
            done.set()


# -- parameters ------------------------------------------------------------------------------


def describe(description: str, unit: str = '', lo: float | None = None,
             hi: float | None = None, *, integer: bool = False,
             read_only: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor: description with its unit and range (checked by rclpy too)."""
    text = description + (f' [{unit}]' if unit else '')
    kwargs: dict[str, Any] = {'description': text, 'read_only': read_only}
    if lo is not None and hi is not None:
        if integer:
            kwargs['integer_range'] = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                    step=0)]
        else:
            kwargs['floating_point_range'] = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
        kwargs['additional_constraints'] = f'{lo} <= value <= {hi}'
    return ParameterDescriptor(**kwargs)


def declare(node: Node, name: str, default: Any, description: str, unit: str = '',
            lo: float | None = None, hi: float | None = None, *,
            read_only: bool = False) -> Any:
    """Declare a parameter with a descriptor and return its value (overrides applied)."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    desc = describe(description, unit, lo, hi, integer=integer, read_only=read_only)
    return node.declare_parameter(name, default, desc).value


def refuse(reason: str) -> SetParametersResult:
    """A parameter callback's refusal with its reason."""
    return SetParametersResult(successful=False, reason=reason)


def accept() -> SetParametersResult:
    """A parameter callback's acceptance."""
    return SetParametersResult(successful=True, reason='')


def settable(target: Any, attributes: Mapping[str, str]) -> Callable[[list], SetParametersResult]:
    """A parameter callback: refuses non-finite values, copies parameters onto `target`.

    Args:
        target: the object updated.
        attributes: parameter name -> attribute of `target`.
    """
    def callback(params: list) -> SetParametersResult:
        reason = finite_refusal(params)
        if reason:
            return refuse(reason)
        for p in params:
            if p.name in attributes:
                setattr(target, attributes[p.name], p.value)
        return accept()

    return callback


#: Supervisor states whose entry zeroes the torque: logged as a warning with the reason.
STOP_STATES: Final = frozenset({'fault', 'estop'})


def log_transition(logger: Any, t_s: float, state: str, reason: str) -> None:
    """Log one supervisor state transition: FAULT / ESTOP as a warning, the rest as info.

    The reason of a stop is then in the process's log (and `ros2 launch`'s output), not only
    on balance/state and /diagnostics.
    """
    text = f'balance state {state} at {t_s:.3f} s' + (f': {reason}' if reason else '')
    if str(state) in STOP_STATES:
        logger.warning(text)
    else:
        logger.info(text)


class BusWatch:
    """Logs each bus of a bridge that goes down or comes back, as it happens.

    The bridge keeps the torque off and reopens a dead bus by itself; without this the
    only trace is in /diagnostics (a missing can0 showed in the log only at exit). A bus
    still down is logged again every `repeat` updates.

    Args:
        logger: an rclpy logger.
        labels: bus name -> how to name it in the log (e.g. 'socketcan/can0'); a bus
            without one is named as is.
        repeat: updates between two reports of a bus that stays down.
    """

    def __init__(self, logger: Any, labels: Mapping[str, str] | None = None,
                 repeat: int = 30) -> None:
        self.logger = logger
        self.labels = dict(labels or {})
        self.repeat = repeat
        self._down_for: dict[str, int] = {}

    def update(self, buses_up: Mapping[str, bool], last_error: str) -> None:
        """Log the changes since the last call (buses_up: bus name -> open)."""
        for name, up in buses_up.items():
            if up:
                if self._down_for.pop(name, None) is not None:
                    self.logger.info(f'bus {self.labels.get(name, name)} is up again')
                continue
            n = self._down_for.get(name, 0)
            if n % self.repeat == 0:
                self.logger.error(
                    f'bus {self.labels.get(name, name)} is down ({last_error or "not opened"}): '
                    'no sensor data, torque off; the bridge keeps trying to reopen it')
            self._down_for[name] = n + 1


class RateGate:
    """Decimates the 1 kHz cycles to `rate_hz` (never a burst after a stall).

    Args:
        rate_hz: the publishing rate, Hz (may be changed at any time).
        period_s: the cycle period, s.
    """

    def __init__(self, rate_hz: float, period_s: float) -> None:
        self.rate_hz = rate_hz
        self.period_s = period_s
        self._next_s = -math.inf

    def due(self, now_s: float) -> bool:
        """True when the cycle at `now_s` is to be published."""
        if now_s < self._next_s:
            return False
        self._next_s = max(self._next_s + 1.0 / self.rate_hz, now_s - self.period_s)
        return True


def create_publishers(node: Node, names: Sequence[str]) -> dict[str, Any]:
    """A publisher per topic of the table on `node` (latched QoS for on-change topics).

    balance/state also offers liveliness (`state_qos`), in every mode.
    """
    types = ros_types()
    pubs = {}
    for name in names:
        spec = TOPIC_BY_NAME[name]
        cls = getattr(types, spec.msgtype.rsplit('/', 1)[1])
        qos = (SENSOR_QOS if spec.rate_hz != 0.0 else
               state_qos() if name == 'balance/state' else LATCHED_QOS)
        pubs[name] = node.create_publisher(cls, name, qos)
    return pubs


def declare_realtime(node: Node) -> dict[str, Any]:
    """Declare a cycle thread's real-time settings (read-only); return them as keywords.

    Returns:
        `DeadlineLoop`'s keywords: `realtime_priority` (SCHED_FIFO priority, 0 = none),
        `cpu_latency_us` (the PM QoS CPU wake-up latency held while the cycle runs, -1 = not
        asked), `busy_wait_us` (the clock polled instead of sleeping for the last µs before
        each deadline, 0 = sleep all the way).
    """
    priority = declare(node, 'realtime_priority', 0, 'SCHED_FIFO priority of the cycle '
                       'thread (0 = none)', '', 0, 99, read_only=True)
    latency = declare(node, 'cpu_latency_us', -1, 'CPU wake-up latency held while the cycle '
                      'runs (/dev/cpu_dma_latency, PM QoS; -1 = not asked)', 'µs', -1, 10000,
                      read_only=True)
    busy_wait = declare(node, 'busy_wait_us', 0.0, 'the cycle thread polls the clock instead '
                        'of sleeping for the last this-many µs before each deadline (holding '
                        'the GIL: a wake-up delayed by the scheduler or another thread starts '
                        'the cycle on time; costs that share of a core; 0 = sleep all the way)',
                        'µs', 0.0, 500.0, read_only=True)
    return {'realtime_priority': priority, 'cpu_latency_us': latency, 'busy_wait_us': busy_wait}


def finite_refusal(params: Sequence[Any]) -> str | None:
    """Why a parameter change must be refused for a non-finite number (None if all finite)."""
    for p in params:
        v = p.value
        values = v if isinstance(v, (list, tuple)) else [v]
        for x in values:
            if isinstance(x, float) and not math.isfinite(x):
                return f'{p.name}: {x} is not finite'
    return None


# -- diagnostics -----------------------------------------------------------------------------


class Diagnostics:
    """Publishes diagnostic_msgs/DiagnosticArray on /diagnostics from plain statuses.

    Args:
        node: the publishing node.
    """

    def __init__(self, node: Node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.types = ros_types()
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def publish(self, stamp_s: float, statuses: Sequence[DiagnosticData]) -> None:
        """Publish one array."""
        self._pub.publish(diagnostic_array(self.types, stamp_s, statuses))


def level_of(faults: Sequence[str], warnings: Sequence[str] = ()) -> int:
    """DIAG_ERROR with faults, DIAG_WARN with warnings only, else DIAG_OK."""
    if faults:
        return DIAG_ERROR
    return DIAG_WARN if warnings else DIAG_OK


# -- executables -----------------------------------------------------------------------------


def executor_kind(node: Node) -> str:
    """Declare (once) and return the node's `executor` parameter."""
    if not node.has_parameter('executor'):
        node.declare_parameter('executor', 'events', describe(
            "executor spinning the node: 'events' (rclpy.experimental.EventsExecutor) or "
            "'single' (SingleThreadedExecutor)", read_only=True))
    kind = node.get_parameter('executor').value
    if kind not in EXECUTORS:
        msg = f'executor must be one of {EXECUTORS}, got {kind!r}'
        raise ValueError(msg)
    return kind


def run_standalone(make_nodes: Callable[..., Any], args: Sequence[str]) -> int:
    """Run nodes until SIGINT / SIGTERM, then stop them in order and exit 0 (no traceback).

    Order on a signal: the nodes' `stop()` (a cycle thread ends, the bridge sends its
    zero-torque frames), the executor, `destroy_node()`, `rclpy.shutdown()`.

    Args:
        make_nodes: called with `context=`; returns a node or a list of nodes (each may
            have `start()` / `stop()`).
        args: the command line (sys.argv).

    Returns:
        The exit code: 0 after a signal; 2 when a parameter or configuration is refused at
        start (bad input, as the `biped-balance` command exits); 1 when start-up failed
        otherwise or the cycle stopped (the reason on stderr, one line).
    """
    import faulthandler
    import sys

    faulthandler.register(signal.SIGUSR1, all_threads=True)  # kill -USR1: thread stacks
    with StopSignals() as signals:
        ctx = init_context(args)
        nodes: list[Any] = []
        runner = None
        code = 0
        try:
            made = make_nodes(context=ctx)
            nodes = list(made) if isinstance(made, (list, tuple)) else [made]
            executor = make_executor(executor_kind(nodes[0]), ctx)
            for n in nodes:
                executor.add_node(n)
            for n in nodes:
                if hasattr(n, 'start'):
                    n.start()
            runner = ExecutorThread(executor).start()
            while not signals.event.wait(0.2):
                if any(getattr(getattr(n, 'loop', None), 'error', None) for n in nodes):
                    code = 1
                    break
        except (ValueError, ParameterException, NameValidationException) as exc:
            # bad input: ConfigError is a ValueError (an unknown scenario too); a -p of the
            # wrong type (`-p gil_switch_interval_us:=500` for a double) is a
            # ParameterException
            print(f'error: {exc}', file=sys.stderr)
            code = 2
        except (OSError, RuntimeError) as exc:
            print(f'error: {exc}', file=sys.stderr)
            code = 1
        finally:
            for n in reversed(nodes):
                if hasattr(n, 'stop'):
                    n.stop()
            for n in nodes:
                loop = getattr(n, 'loop', None)
                if loop is not None and loop.error is not None:
                    print(f'error: cycle stopped: {type(loop.error).__name__}: {loop.error}',
                          file=sys.stderr)
                    code = 1
            if runner is not None:
                runner.stop()
            for n in nodes:
                n.destroy_node()
            if ctx.ok():
                rclpy.shutdown(context=ctx)
    return code
