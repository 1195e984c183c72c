"""The suite face's publishing: each cycle record's topics, margins and events, live and bagged."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from biped_balance.nodes.suite_records import CYCLE_TOPICS, PUBLISHER_NODE
from biped_balance.recording import (
    BagWriter,
    stamp_ns_of,
)
from biped_common.messages import (
    TOPICS,
    json_string,
    json_text,
    split_stamp,
)
from biped_common.nodes.dds import SENSOR_QOS, create_publishers
from biped_common.nodes.health import log_transition
from hardware_bridge.nodes.bridge_node import (
    raw_stamp_ns,
)

#: A face that reads more due records than this at once is behind (starved of CPU): it
#: publishes only the newest this many and writes every one to the bag, so the recording
#: stays whole and the face catches up before the ring overwrites records it has not read.
PUBLISH_BACKLOG_RECORDS = 50


class SuitePublishing:
    """What `BalanceSuite` publishes and bags (a mixin: its state is the suite's, set up there)."""

    def _make_publishers(self) -> dict[str, Any]:
        """A publisher per topic on the node that owns it (serialised bytes are published)."""
        from biped_common.messages import ros_types

        self.ros_types = ros_types()
        nodes = {'hardware_bridge': self.bridge_node, 'cop_estimator': self.cop_node,
                 'balance': self.balance_node, 'balance_suite': self,
                 'mock_hardware': self.mock_node}
        owner = dict(PUBLISHER_NODE)
        if self.mock_node is not None:
            owner.update(dict.fromkeys(CYCLE_TOPICS[8:], 'mock_hardware'))
        pubs: dict[str, Any] = {}
        for node_name in set(owner.values()):
            pubs.update(create_publishers(nodes[node_name], [
                t for t, n in owner.items() if n == node_name]))
        return pubs

    def _open_bag(self, info: dict[str, Any]) -> None:
        stamp = time.strftime('%Y%m%d-%H%M%S', time.gmtime())
        name = f'{self.run_spec.name if self.run_spec else "robot"}-{stamp}'
        self.bag = BagWriter(Path(self.record_dir) / name,
                             custom_data={'biped_balance.run_info': json_text(info)})
        self.bag.open()
        for spec in TOPICS:
            if spec.name in self.pubs or spec.name == '/diagnostics':
                self.bag.add_topic(spec.name)
        self.bag.write('run_info', json_string(self.bag_types, info),
                       stamp_ns_of(time.monotonic()))

    def _on_records(self, records: np.ndarray) -> None:
        """A batch of records: statistics, then every due one published and bagged."""
        self.window.add(records)
        self.last_record = records[-1]
        truth = self.run_spec is not None
        handles = self._handles
        bag = self.bag
        due = self.rate.due
        starts = records['t_start_ns'].tolist()
        self._publish_margins(records)
        picked = records[[i for i, t in enumerate(starts) if due(t * 1e-9)]]
        if not picked.size:
            self._drain_bag_queue()
            return
        remember = self._remember_own
        stamps = picked['command_stamp_s'].tolist()
        # the bag's message sequence: the record's number (a step over one is a lost record)
        seqs = (picked['seq'] % 2**32).tolist()
        # Behind (a starved face): the live topics get the newest records, the bag every one.
        live_from = picked.size - PUBLISH_BACKLOG_RECORDS if bag is not None else 0
        for i, ((ns, items), cmd_stamp, seq) in enumerate(zip(self.encode.batch(picked, truth),
                                                              stamps, seqs, strict=True)):
            if i < live_from:
                bag.write_many(ns, items, seq)
                self.publishes_skipped_behind += 1
                continue
            if remember:
                self._remember(cmd_stamp)
            # rclpy's Publisher.publish(bytes) is this plus type checks; kept: the handle's
            # context, which holds off its destruction while in use
            try:
                for name, data in items:
                    h = handles[name]
                    with h:
                        h.publish_raw(data)
            except Exception as exc:  # counted on /diagnostics; the next record is tried
                self.publish_errors += 1
                self.last_publish_error = f'{type(exc).__name__}: {exc}'
            if bag is not None:
                bag.write_many(ns, items, seq)
            self.records_published += 1
        self._drain_bag_queue()

    def _publish_margins(self, records: np.ndarray) -> None:
        """balance/margin of every margin_decimation-th record (and into the bag)."""
        dec = self.margin_decimation
        seen = self._margin_seen
        self._margin_seen = seen + len(records)
        rows = range((-seen) % dec, len(records), dec)
        if not rows:
            return
        margins = records['margin']
        stamps = records['sample_stamp_s']
        seqs = records['seq']
        h = self._margin_handle
        for i in rows:
            data = self._margin_encoder.encode(margins[i].tolist())
            try:
                with h:
                    h.publish_raw(data)
            except Exception as exc:  # counted on /diagnostics, as the cycle topics'
                self.publish_errors += 1
                self.last_publish_error = f'{type(exc).__name__}: {exc}'
            if self.bag is not None:
                self.bag.write_many(stamp_ns_of(float(stamps[i])), [('balance/margin', data)],
                                    int(seqs[i]) % 2**32)

    def _drain_bag_queue(self) -> None:
        q = self._bag_queue
        while q:
            topic, msg, ns = q.popleft()
            if self.bag is not None:
                self.bag.write(topic, msg, ns)

    def _on_event(self, kind: str, text: str, _t_s: float) -> None:
        """An event of the cycle process (reader thread; start and stop: the caller's)."""
        if kind == 'transition' and not self._publishing:
            self._held_events.append((kind, text, _t_s))
        elif kind == 'transition':
            obj = json.loads(text)
            self.transitions.append((obj['t'], obj['state'], obj['reason']))
            self.pubs['balance/state'].publish(json_string(self.ros_types, obj))
            log_transition(self.get_logger(), obj['t'], obj['state'], obj['reason'])
            if self.bag is not None:
                self.bag.write('balance/state', json_string(self.bag_types, obj),
                               stamp_ns_of(time.monotonic()))
        else:
            self.host_event(kind, text)

    def _remember(self, stamp_s: float) -> None:
        sec, nanosec = split_stamp(stamp_s)
        key = sec * 1_000_000_000 + nanosec
        own = self._own_stamps
        if len(own) == own.maxlen:
            self._own_set.discard(own[0])
        own.append(key)
        self._own_set.add(key)

    def _watch_joint_commands(self) -> None:
        """Subscribe to joint_commands once a publisher other than the suite's appears."""
        if self._commands_subscription is not None:
            return
        topic = self.pubs['joint_commands'].topic_name  # resolved and remapped
        if self.bridge_node.count_publishers(topic) > 1:
            self._remember_own = True  # before: every own message it receives is known
            self._commands_subscription = self.bridge_node.create_subscription(
                JointState, topic, self._on_joint_commands, SENSOR_QOS, raw=True)
            self.get_logger().info(f'another publisher on {topic}: its messages are '
                                   'ignored and counted (composed mode)')

    def _on_joint_commands(self, data: bytes) -> None:
        """Count joint_commands not published by this suite: they are ignored."""
        try:
            key = raw_stamp_ns(data)
        except Exception:  # a malformed message is an outside one too
            key = -1
        if key not in self._own_set:
            self.outside_commands += 1
            if self.outside_commands in (1, 10, 100, 1000) or self.outside_commands % 10000 == 0:
                self.get_logger().warning(
                    f'ignored {self.outside_commands} joint_commands from outside the process '
                    '(composed mode: only the balance core of the cycle commands torque)')
