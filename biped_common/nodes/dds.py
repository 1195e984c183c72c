"""DDS for the rclpy adapters: the loopback profile, the QoS of each kind of topic, publishers."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, Final

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from biped_common.config_files import shipped_config
from biped_common.messages import (
    TOPIC_BY_NAME,
    ros_types,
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
