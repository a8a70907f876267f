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
from ros_helpers import ros_args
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


def test_a_lifecycle_node_left_under_its_executor_leaves_the_graph_once_freed():
    # the pattern a test leaves behind: the controller (a LifecycleNode) still added to a live
    # EventsExecutor (nodes.runner.make_executor) and held by a reference cycle
    from nt_event_control.nodes.controller_node import ControllerNode
    from nt_event_control.nodes.runner import make_executor

    domain_id = domains.private()
    left = rclpy.Context()
    rclpy.init(args=['test'] + ros_args({}), context=left, domain_id=domain_id)
    holder = {}
    holder['node'] = ControllerNode(context=left)
    holder['executor'] = make_executor(context=left)
    holder['executor'].add_node(holder['node'])
    holder['self'] = holder  # a cycle
    holder['executor'].spin_once(timeout_sec=0.05)
    rclpy.shutdown(context=left)
    looker_ctx = rclpy.Context()
    rclpy.init(args=[], context=looker_ctx, domain_id=domain_id)
    looker = rclpy.create_node('looker', context=looker_ctx)

    def names_seen(want, timeout):
        end = time.monotonic() + timeout
        while ('controller' in looker.get_node_names()) != want and time.monotonic() < end:
            time.sleep(0.05)
        return 'controller' in looker.get_node_names()

    try:
        assert names_seen(True, 30.0)  # shut down, still in the graph
        assert free_shut_down_contexts() >= 1
        assert not names_seen(False, 30.0)
    finally:
        looker.destroy_node()
        rclpy.shutdown(context=looker_ctx)
