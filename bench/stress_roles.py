"""The ROS roles of bench/stress.py, each run in its own process (`stress.py --role ...`).

The monitor (/diagnostics cycle windows and balance/state transitions as JSON lines), the
paused RELIABLE subscriber, the joint_commands flood and the joiners; rclpy is imported here
only, inside each role, never in the stress process itself.
"""

from __future__ import annotations

import json
import os
import signal
import time


def ros_node(name: str):
    """Initialise rclpy and make a node of that name: (rclpy, node)."""
    import rclpy

    rclpy.init()
    return rclpy, rclpy.create_node(name)


def sensor_qos():
    """The roles' QoS: keep last 10, reliable."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE)


def role_monitor(out_file: str) -> int:
    """Write /diagnostics cycle windows and balance/state transitions as JSON lines."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rclpy, node = ros_node('stress_monitor')
    f = open(out_file, 'a', buffering=1)  # noqa: SIM115 (closed at exit)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            f.write(json.dumps({'t_ns': time.monotonic_ns(), 'kind': 'diag', 'name': st.name,
                                'level': int.from_bytes(st.level, 'little')
                                if isinstance(st.level, bytes) else int(st.level),
                                'message': st.message,
                                'values': {kv.key: kv.value for kv in st.values}}) + '\n')

    def on_state(msg: String) -> None:
        f.write(json.dumps({'t_ns': time.monotonic_ns(), 'kind': 'state',
                            'data': msg.data}) + '\n')

    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    node.create_subscription(String, 'balance/state', on_state, latched)
    stop = stop_flag()
    print('ready', flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    f.close()
    node.destroy_node()
    rclpy.shutdown()
    return 0


def stop_flag() -> list:
    """A list that becomes non-empty on SIGINT / SIGTERM."""
    flag: list = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, _f: flag.append(s))
    return flag


def role_subscriber(topic: str) -> int:
    """A RELIABLE depth-10 subscriber of a 1 kHz topic (SIGSTOPped by the stress)."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    rclpy, node = ros_node('stress_sub_' + topic.replace('/', '_'))
    cls = JointState if topic == 'joint_states' else WrenchStamped
    count = [0]
    node.create_subscription(cls, topic, lambda _m: count.__setitem__(0, count[0] + 1),
                             sensor_qos())
    stop = stop_flag()
    print('ready', flush=True)
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(json.dumps({'received': count[0]}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def role_flood(rate_hz: float, seconds: float) -> int:
    """Publish JointState on joint_commands at rate_hz for seconds (paced, no bursts).

    The message is serialised once and published as bytes (`Publisher.publish` takes a
    serialised message): a hostile publisher need not build a message per send, and one
    Python process then floods several times faster than through the message type.
    """
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rclpy, node = ros_node(f'stress_flood_{os.getpid()}')
    pub = node.create_publisher(JointState, 'joint_commands', sensor_qos())
    raw = serialize_message(JointState(name=['left_ankle_pitch'], effort=[0.0]))
    stop = stop_flag()
    print('ready', flush=True)
    period = 1.0 / rate_hz
    t0 = time.perf_counter()
    n = 0
    while not stop and time.perf_counter() - t0 < seconds:
        due = int((time.perf_counter() - t0) / period) + 1
        while n < due:
            pub.publish(raw)
            n += 1
        time.sleep(min(period, 0.0005))
    elapsed = time.perf_counter() - t0
    print(json.dumps({'published': n, 'rate_hz': n / elapsed if elapsed else 0.0}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def role_joiner(kind: str, seconds: float) -> int:
    """Join the graph for `seconds` doing `kind` (read-only: no stop/reset/start)."""
    rclpy, node = ros_node(f'stress_joiner_{kind}_{os.getpid()}')
    stop = stop_flag()
    done = {'kind': kind, 'received': 0, 'calls': 0, 'answered': 0}
    futures: list = []
    clients: list = []
    if kind in ('echo', 'hz'):
        from geometry_msgs.msg import PointStamped
        from sensor_msgs.msg import JointState

        cls, topic = (JointState, 'joint_states') if kind == 'echo' else (PointStamped, 'cop')
        node.create_subscription(cls, topic, lambda _m: done.__setitem__(
            'received', done['received'] + 1), sensor_qos())
    elif kind in ('params', 'bridge_params'):
        from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters

        target = '/balance' if kind == 'params' else '/hardware_bridge'
        clients = [(node.create_client(ListParameters, f'{target}/list_parameters'),
                    ListParameters),
                   (node.create_client(GetParameters, f'{target}/get_parameters'),
                    GetParameters),
                   (node.create_client(DescribeParameters, f'{target}/describe_parameters'),
                    DescribeParameters)]
    elif kind == 'pubsub':
        from std_msgs.msg import String

        pub = node.create_publisher(String, f'stress/chatter_{os.getpid()}', 10)
        node.create_subscription(String, f'stress/chatter_{os.getpid()}', lambda _m: (
            done.__setitem__('received', done['received'] + 1)), 10)
        node.create_timer(0.01, lambda: pub.publish(String(data='chatter')))
    names: list[str] = []
    end = time.monotonic() + seconds
    next_call = 0.0
    while not stop and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        if clients and time.monotonic() >= next_call:
            next_call = time.monotonic() + 0.2
            for client, srv in clients:
                if not client.service_is_ready():
                    continue
                req = srv.Request()
                if srv.__name__ != 'ListParameters':
                    req.names = names[:5] or ['use_sim_time']
                futures.append((srv.__name__, client.call_async(req)))
                done['calls'] += 1
        for name, fut in list(futures):
            if fut.done():
                futures.remove((name, fut))
                done['answered'] += 1
                result = fut.result()
                if name == 'ListParameters' and result is not None:
                    names = list(result.result.names)
    print(json.dumps(done), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0
