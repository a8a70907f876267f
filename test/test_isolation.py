# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What one test leaves in DDS does not reach the next (conftest's ``free_shut_down_contexts``).

Plain pytest (what ``colcon test`` runs) runs every test file in one process, and the private
domain ids are handed out in turn: a context shut down with a node still alive keeps that node's
writers in the graph, where a later test on the same id meets them as second writers.
"""

import time

import domains
import rclpy
from ros_helpers import free_shut_down_contexts
from std_msgs.msg import Float64


TOPIC = '/isolation_probe'


def publishers_seen(node, want: int, timeout: float) -> int:
    end = time.monotonic() + timeout
    while node.count_publishers(TOPIC) != want and time.monotonic() < end:
        time.sleep(0.05)
    return node.count_publishers(TOPIC)


def test_a_shut_down_context_with_a_live_node_leaves_the_graph_once_freed():
    domain_id = domains.private()
    left = rclpy.Context()
    rclpy.init(args=[], context=left, domain_id=domain_id)
    node = rclpy.create_node('left_behind', context=left)
    node.create_publisher(Float64, TOPIC, 10)
    rclpy.shutdown(context=left)  # the node itself never destroyed, as a failed test leaves it
    looker_ctx = rclpy.Context()
    rclpy.init(args=[], context=looker_ctx, domain_id=domain_id)
    looker = rclpy.create_node('looker', context=looker_ctx)
    try:
        # the writer outlives the shutdown: what the next test on this id would meet
        assert publishers_seen(looker, 1, 30.0) == 1
        assert free_shut_down_contexts() >= 1
        assert publishers_seen(looker, 0, 30.0) == 0
        assert looker_ctx.ok()  # a context in use is kept
        rclpy.utilities.get_default_context().ok()  # rclpy's own not destroyed (would raise)
    finally:
        looker.destroy_node()
        rclpy.shutdown(context=looker_ctx)
