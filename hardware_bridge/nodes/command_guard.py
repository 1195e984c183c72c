"""Who may command torque in distributed mode: one node, named at start, and its state.

rclpy (Jazzy) tells a subscription nothing about the publisher of a message: a callback
taking two arguments gets the message info as a dict of `source_timestamp`,
`received_timestamp`, `publication_sequence_number` and `reception_sequence_number`
(rclpy/src/rclpy/subscription.cpp, `take_message`), no publisher gid. What it does tell is
who publishes on a topic: `Subscription.get_publisher_count()` (the publishers matched to
this subscription, from the middleware) and `Node.get_publishers_info_by_topic()` (the
graph: node name, namespace and endpoint gid of each publisher). So the guard accepts a
command only while the subscription is matched to exactly one publisher and the graph names
that publisher as the commanding node: any other publisher on `joint_commands` refuses every
command (counted; the bridge's command goes stale: zero torque) until it is gone. The match
count is read for every message, so a new publisher is seen before its first message is
taken (the middleware matches a writer before it delivers its data); the graph is asked
again whenever the count changes, and once a second.

A node that takes the commanding node's name while the real one is stopped cannot be told
apart this way: that needs DDS-Security (docs/ros-launch.md).
"""

from __future__ import annotations

import json
from typing import Any

from biped_common.faults import Fault, FaultKind, FaultSource

#: balance/state values that stop the torque.
STOP_STATES = frozenset({'fault', 'estop'})


def fully_qualified(namespace: str, name: str) -> str:
    """'/ns/name' of a node's namespace and name."""
    return (namespace.rstrip('/') + '/' + name) if namespace not in ('', '/') else '/' + name


def normalise_node_name(name: str) -> str:
    """A node's fully qualified name as given ('balance' -> '/balance').

    Raises:
        ValueError: empty (the commanding node must be named).
    """
    text = str(name).strip()
    if not text:
        msg = ("command_publisher is empty: name the one node allowed to publish "
               "joint_commands (e.g. '/balance')")
        raise ValueError(msg)
    return text if text.startswith('/') else '/' + text


class CommandGuard:
    """Accepts joint_commands from the one commanding node only; follows its state.

    Used from the node's executor thread (the subscription callbacks).

    Args:
        node: the bridge's rclpy node.
        allowed: the fully qualified name of the commanding node.
        topic: the resolved joint_commands topic.
        subscription: the joint_commands subscription (its matched publishers are read).
    """

    def __init__(self, node: Any, allowed: str, topic: str, subscription: Any) -> None:
        self.node = node
        self.allowed = normalise_node_name(allowed)
        self.topic = topic
        self.subscription = subscription
        self.blocked_reason = 'not vetted yet'
        self.refused = 0  # commands refused (another publisher on the topic)
        self._vetted: tuple[int, tuple] | None = None  # (match count, publisher gids) vetted
        #: the stop the commanding node's state asks for ('' = none): a `commander_fault`
        self.commander_fault: Fault | str = ''
        self.commander_state = ''

    def accept(self) -> bool:
        """Vet the publishers of a command just taken; False: refuse it (counted)."""
        count = self.subscription.get_publisher_count()
        if self._vetted is None or self._vetted[0] != count:
            self.vet(count)
        if self.blocked_reason:
            self.refused += 1
            return False
        return True

    def vet(self, count: int | None = None) -> None:
        """Ask the graph who publishes joint_commands; block unless it is the allowed node only."""
        if count is None:
            count = self.subscription.get_publisher_count()
        infos = self.node.get_publishers_info_by_topic(self.topic)
        names = [fully_qualified(i.node_namespace, i.node_name) for i in infos]
        gids = tuple(sorted(tuple(i.endpoint_gid) for i in infos))
        if count == 1 and names == [self.allowed]:
            reason = ''
        elif count == 0 and not names:
            reason = 'no publisher'
        else:
            others = sorted(n for n in names if n != self.allowed)
            reason = (f'joint_commands has {count} matched publisher(s), the graph names '
                      f'{sorted(names)}; only one, {self.allowed}, may command'
                      + (f' (others: {", ".join(others)})' if others else ''))
        self.blocked_reason = reason
        # the graph may lag the match: vet again on the next message until they agree
        self._vetted = (count, gids) if len(infos) == count else None

    def on_state(self, data: str) -> Fault | str:
        """A balance/state message (JSON {'t', 'state', 'reason'}): the fault it asks for.

        FAULT or ESTOP -> `commander_fault` set ('commander_fault: ...'), whoever published
        it (a stop is always safe); any other state releases it. Returns `commander_fault`.
        """
        try:
            state = json.loads(data)
            value = str(state.get('state', ''))
            reason = str(state.get('reason', ''))
        except (ValueError, AttributeError):
            return self.commander_fault
        self.commander_state = value
        if value in STOP_STATES:
            self.commander_fault = Fault(
                FaultKind.COMMANDER_FAULT,
                f'{self.allowed} reports {value.upper()}' + (f' ({reason})' if reason else ''),
                source=FaultSource.GUARD)
        else:
            self.commander_fault = ''
        return self.commander_fault
