"""rclpy start and stop: signals, executors, and `run_standalone` (every node's main).

`init_context` initialises rclpy without its signal handlers (ours stop the cycle first).
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from biped_common.nodes.parameters import describe

#: Executors the nodes accept for their `executor` parameter.
EXECUTORS: Final = ('events', 'single')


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
    """SIGINT / SIGTERM are noted instead of raising (the main thread then shuts down).

    Use as a context manager in the main thread; the previous handlers are restored. The
    handler only appends to a list: it runs in the main thread between two bytecodes, and
    setting a `threading.Event` there deadlocks when the signal comes while that thread is
    inside the same event's `wait` (holding its condition's lock). Wait with `wait`.

    Attributes:
        event: set (by `wait`, in the waiting thread) once a signal was received.
        received: the signals received, in order.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.received: list[int] = []
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, _frame: object) -> None:
        self.received.append(signum)

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to timeout_s (a signal ends the sleep early); True once one was received."""
        if not self.received:
            time.sleep(timeout_s)
        if self.received:
            self.event.set()
            return True
        return False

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
            while not signals.wait(0.2):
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
