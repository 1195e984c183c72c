"""cop_estimator node standalone: same-stamp wrench pairs in, the three CoP points out."""

from __future__ import annotations

import math

import pytest

from balance_controller.cop_estimator import CopEstimator
from biped_common.messages import read_point, wrench_stamped

#: Deadline of every wait on the graph, s: generous (a loaded machine makes the test
#: slower, never red; what is waited for must happen, and be right).
DEADLINE_S = 60.0


@pytest.fixture
def estimator(ros_context, ros_probe_class, ros_spinning):
    from balance_controller.nodes.cop_estimator_node import CopEstimatorNode

    node = CopEstimatorNode(context=ros_context)
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [node, probe.node]):
        yield node, probe


def test_cop_of_each_wrench_pair_with_its_stamp(estimator):
    from geometry_msgs.msg import WrenchStamped

    _, probe = estimator
    left = probe.node.create_publisher(WrenchStamped, 'left_foot/wrench', 10)
    right = probe.node.create_publisher(WrenchStamped, 'right_foot/wrench', 10)
    t = probe.types
    stamp = 100.0

    def send() -> bool:
        nonlocal stamp
        stamp += 0.001
        left.publish(wrench_stamped(t, stamp, 'left_sole', (0, 0, 20.0), (0.1, -0.2, 0.0)))
        right.publish(wrench_stamped(t, stamp, 'right_sole', (0, 0, 20.0), (0.1, -0.2, 0.0)))
        return probe.count('cop') >= 5

    assert probe.wait_for(send, DEADLINE_S, poll_s=0.01)
    want = CopEstimator().update(0.0, (20.0, 0.1, -0.2), (20.0, 0.1, -0.2))
    got_stamp, frame, (x, y, _) = read_point(probe.last('cop'))
    assert frame == 'base_footprint' and 100.0 < got_stamp <= stamp
    assert x == pytest.approx(want.cop_x_in_base_m) and y == pytest.approx(want.cop_y_in_base_m)
    _, lframe, (lx, ly, _) = read_point(probe.last('left_foot/cop'))
    assert lframe == 'left_sole' and (lx, ly) == pytest.approx(want.left_cop_in_sole_m)
    # an unloaded robot: untrusted, NaN
    def send_unloaded() -> bool:
        nonlocal stamp
        stamp += 0.001
        left.publish(wrench_stamped(t, stamp, 'left_sole', (0, 0, 0.1), (0, 0, 0)))
        right.publish(wrench_stamped(t, stamp, 'right_sole', (0, 0, 0.1), (0, 0, 0)))
        return math.isnan(read_point(probe.last('cop'))[2][0])

    assert probe.wait_for(send_unloaded, DEADLINE_S, poll_s=0.05)
    [bad] = probe.set_parameters('/cop_estimator', {'min_total_force_n': 0.0})
    assert not bad.successful and 'min_total_force_n' in bad.reason
