"""The topic table of the node suite and its bags as data: names, types, rates, frames."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

#: Frame of the whole-robot CoP (x forward, y left, z up; REP-103).
BASE_FRAME: Final = 'base_footprint'
#: Frames of the per-foot wrenches and CoPs (origin at the sole centre).
LEFT_SOLE_FRAME: Final = 'left_sole'
RIGHT_SOLE_FRAME: Final = 'right_sole'


@dataclass(frozen=True, slots=True)
class TopicSpec:
    """One topic of the graph.

    Attributes:
        name: relative topic name (a bag stores it as '/' + name, or under a namespace);
            a leading '/' marks a global name (`/diagnostics`).
        msgtype: ROS 2 type name, 'pkg/msg/Name'.
        rate_hz: nominal publishing rate, Hz (0: on change or once).
        publisher: the node that publishes it.
        frame_id: header.frame_id ('' when the type has no header or none is used).
        content: what the message carries, with units.
    """

    name: str
    msgtype: str
    rate_hz: float
    publisher: str
    frame_id: str
    content: str


#: Every topic of the loop (the README's topic table) plus the supervisor state and run description.
TOPICS: Final[tuple[TopicSpec, ...]] = (
    TopicSpec('joint_states', 'sensor_msgs/msg/JointState', 1000.0, 'hardware_bridge', '',
              '6 joints: position rad, filtered velocity rad/s, applied effort N·m'),
    TopicSpec('left_foot/wrench', 'geometry_msgs/msg/WrenchStamped', 1000.0, 'hardware_bridge',
              LEFT_SOLE_FRAME, 'Fz N, Mx and My N·m about the left sole centre'),
    TopicSpec('right_foot/wrench', 'geometry_msgs/msg/WrenchStamped', 1000.0,
              'hardware_bridge', RIGHT_SOLE_FRAME,
              'Fz N, Mx and My N·m about the right sole centre'),
    TopicSpec('load_cells', 'std_msgs/msg/Float64MultiArray', 1000.0, 'hardware_bridge', '',
              'the 8 cell forces, N; layout.dim[0].label = the cell names, comma-joined'),
    TopicSpec('cop', 'geometry_msgs/msg/PointStamped', 1000.0, 'cop_estimator', BASE_FRAME,
              'whole-robot CoP, m (NaN when not trusted); stamp = sample time'),
    TopicSpec('left_foot/cop', 'geometry_msgs/msg/PointStamped', 1000.0, 'cop_estimator',
              LEFT_SOLE_FRAME, 'left foot CoP in its sole frame, m (NaN when not trusted)'),
    TopicSpec('right_foot/cop', 'geometry_msgs/msg/PointStamped', 1000.0, 'cop_estimator',
              RIGHT_SOLE_FRAME, 'right foot CoP in its sole frame, m (NaN when not trusted)'),
    TopicSpec('joint_commands', 'sensor_msgs/msg/JointState', 1000.0, 'balance', '',
              'effort = commanded torque per joint, N·m; stamp = stamp of its sample'),
    TopicSpec('balance/margin', 'std_msgs/msg/Float64MultiArray', 100.0, 'balance', '',
              'per plane (sagittal, frontal): the CoP distance to the support edge m, the '
              'torque headroom to the no-tip bound N·m, that bound N·m, the tip warning 0/1; '
              'layout.dim[0].label = the 8 labels, comma-joined; every margin_decimation '
              'cycles (default 10)'),
    TopicSpec('balance/state', 'std_msgs/msg/String', 0.0, 'balance', '',
              'JSON {"t": s, "state": ..., "reason": ...} on every supervisor transition'),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 1.0, 'every node', '',
              'loop period stats, latency, overruns, state, faults'),
    TopicSpec('run_info', 'std_msgs/msg/String', 0.0, 'balance_suite / lockstep runner', '',
              'JSON: scenario, gains, law, model and calibration parameters, version'),
    TopicSpec('mock/truth/joint_states', 'sensor_msgs/msg/JointState', 1000.0,
              'mock_hardware', '', 'true joint angles rad and rates rad/s of the simulated robot'),
    TopicSpec('mock/truth/cop', 'geometry_msgs/msg/PointStamped', 1000.0, 'mock_hardware',
              BASE_FRAME, 'true whole-robot CoP, m (NaN when no foot touches)'),
    TopicSpec('mock/truth/ground', 'geometry_msgs/msg/Vector3Stamped', 1000.0,
              'mock_hardware', BASE_FRAME, 'x = ground roll rad, y = ground pitch rad, z = 0'),
    TopicSpec('mock/truth/push', 'geometry_msgs/msg/Vector3Stamped', 1000.0, 'mock_hardware',
              BASE_FRAME, 'push force on the body at its CoM, N'),
)

#: TopicSpec by name.
TOPIC_BY_NAME: Final[dict[str, TopicSpec]] = {t.name: t for t in TOPICS}


def bag_topic_name(name: str, namespace: str = '') -> str:
    """Return the absolute name of a topic as a bag (or the graph) holds it.

    Args:
        name: a relative name ('joint_states') or a global one ('/diagnostics').
        namespace: the graph's namespace ('' or 'robot1' or '/robot1').

    Returns:
        '/joint_states', '/robot1/joint_states', '/diagnostics' (globals ignore it).
    """
    if name.startswith('/'):
        return name
    ns = namespace.strip('/')
    return f'/{ns}/{name}' if ns else f'/{name}'
