"""Distributed-mode fixtures: the mock graph as three processes, and an observer node."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterator

import pytest


class Observer:
    """A node in the test process that records what the graph publishes (bounded waits).

    Args:
        context: an initialised rclpy context.
        topics: name -> message class; '/diagnostics' and transient-local 'balance/state'
            are subscribed with the matching QoS.
        namespace: the graph's namespace ('' = none).
    """

    def __init__(self, context, topics: dict[str, type], namespace: str = '') -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile

        self.node = Node('distributed_test_observer', context=context,
                         namespace=namespace or '/')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = defaultdict(list)
        self.received_s: dict[str, list[float]] = defaultdict(list)
        self.hooks: list[Callable[[str, object], None]] = []
        #: some joint_commands message carried a non-zero effort
        self.torque_commanded = False
        latched = QoSProfile(depth=20, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for name, msg_type in topics.items():
            qos = latched if name == 'balance/state' else 10
            self.node.create_subscription(msg_type, name, self._callback(name), qos)

    def _callback(self, name: str):
        def store(msg) -> None:
            self.messages[name].append(msg)
            self.received_s[name].append(time.monotonic())
            if name == 'joint_commands' and not self.torque_commanded:
                self.torque_commanded = any(e != 0.0 for e in msg.effort)
            for hook in self.hooks:
                hook(name, msg)
        return store

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until predicate() or timeout_s; return predicate()."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def close(self) -> None:
        """Destroy the node and the executor."""
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def observer_factory(ros_context) -> Iterator[Callable[..., Observer]]:
    """Make Observers on the test's rclpy context; destroyed after the test."""
    made: list[Observer] = []

    def make(topics: dict[str, type], namespace: str = '') -> Observer:
        made.append(Observer(ros_context, topics, namespace))
        return made[-1]

    yield make
    for o in made:
        o.close()
