# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The test harness keeps a failed test's writers from meeting the tests after it.

Under the one-writer rule (doc/one_writer.md) a ``u_q_command`` writer left alive by an earlier
test on the same domain is a second writer for the next test's plant or bridge.  pytest keeps a
failed test's traceback, and with it the test's nodes: :class:`ros_helpers.RosContext` destroys
the nodes of its context when the block raised.
"""

import time

import domains
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.contract import TOPIC_COMMAND
import pytest
import rclpy
from ros_helpers import RosContext


def _publishers_seen(node, want: int, bound_s: float = 60.0) -> int:
    """Return the u_q_command writers ``node`` sees, once ``want`` or after ``bound_s``."""
    end = time.monotonic() + bound_s
    n = node.count_publishers(TOPIC_COMMAND)
    while n != want and time.monotonic() < end:
        time.sleep(0.05)
        n = node.count_publishers(TOPIC_COMMAND)
    return n


def test_a_failed_blocks_writer_leaves_the_graph_though_its_node_is_still_referenced():
    domain_id = domains.private()
    kept = []  # what pytest's kept traceback does: the node stays referenced
    with RosContext(domain_id=domain_id) as watcher_ctx:
        watcher = rclpy.create_node('watcher', context=watcher_ctx)
        with pytest.raises(RuntimeError, match='a failed test'):
            with RosContext(domain_id=domain_id) as ctx:
                node = rclpy.create_node('leftover', context=ctx)
                create_command_publisher(node)
                kept.append(node)
                assert _publishers_seen(watcher, 1) == 1  # the watcher sees it first
                raise RuntimeError('a failed test')
        assert _publishers_seen(watcher, 0) == 0
        watcher.destroy_node()
    assert kept  # still referenced here, and gone from the graph all the same
