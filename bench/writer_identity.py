# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
What rclpy offers to tell the writers of one topic apart (not a test; prints what it finds).

    python bench/writer_identity.py

Two writer processes (nodes ``writer_a`` and ``writer_b``) publish on ``u_q_command``
with the contract's QoS (:func:`nt_event_control.nodes.contract.create_command_publisher`); a
reader in this process subscribes with a two-argument callback (message and message info), a
liveliness and a matched event callback.  Printed: the message-info keys and values per
writer, what ``get_publishers_info_by_topic`` says of each writer, what the liveliness-changed
and matched events carry, the cost of one ``get_publisher_count`` and one
``get_publishers_info_by_topic`` call (median of 200, microseconds), and what happens to the
events when writer_a is SIGKILLed.  Run it in a private network namespace
(``unshare -n``, loopback up) with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
"""

from __future__ import annotations

import os
import random
import signal
import statistics
import subprocess
import sys
import time


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))

WRITER = """
import sys, time, rclpy
sys.path.insert(0, {root!r})
from std_msgs.msg import Float64MultiArray
from nt_event_control.nodes.contract import create_command_publisher
rclpy.init()
node = rclpy.create_node({name!r}, namespace={ns!r})
pub = create_command_publisher(node)
t0 = time.monotonic()
n = 0
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.02)
    if time.monotonic() - t0 > 3.0 and n < 3:
        n += 1
        pub.publish(Float64MultiArray(data=[{value!r}]))
"""


def main() -> int:
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import qos_check_compatible
    from std_msgs.msg import Float64MultiArray

    from nt_event_control.nodes.contract import qos_command_subscription
    from nt_event_control.nodes.contract import TOPIC_COMMAND

    rclpy.init()
    node = rclpy.create_node('reader')
    infos, live, matched = [], [], []

    def on_msg(msg, info):
        infos.append((time.time_ns(), msg.data[0], dict(info)))

    def fields(e):
        return {a: getattr(e, a) for a in dir(e) if not a.startswith('_')}

    qos = qos_command_subscription(0.5)
    sub = node.create_subscription(
        Float64MultiArray,
        TOPIC_COMMAND,
        on_msg,
        qos,
        event_callbacks=SubscriptionEventCallbacks(
            liveliness=lambda e: live.append((time.monotonic(), fields(e))),
            matched=lambda e: matched.append((time.monotonic(), fields(e))),
        ),
    )
    procs = [
        subprocess.Popen(
            [sys.executable, '-c', WRITER.format(root=ROOT, name=name, ns=ns, value=value)]
        )
        for name, ns, value in (('writer_a', '/', 1.0), ('writer_b', '/', 2.0))
    ]
    t0 = time.monotonic()
    while time.monotonic() - t0 < 6.0:
        rclpy.spin_once(node, timeout_sec=0.02)
    print('message info of each message (rclpy 7.1, rmw_fastrtps_cpp):')
    for t_ns, value, info in infos:
        print(
            f'  value {value}: {info}; received_timestamp - time.time_ns() at the callback = '
            f"{(info['received_timestamp'] - t_ns) / 1e3:.0f} us"
        )
    print('get_publishers_info_by_topic:')
    for e in node.get_publishers_info_by_topic(TOPIC_COMMAND):
        ns = e.node_namespace.rstrip('/')
        print(
            f'  node {ns}/{e.node_name}, gid '
            f'{bytes(e.endpoint_gid).hex()} ({len(bytes(e.endpoint_gid))} bytes), liveliness '
            f'{e.qos_profile.liveliness.name}, lease {e.qos_profile.liveliness_lease_duration}, '
            f'compatible with the reader: {qos_check_compatible(e.qos_profile, qos)[0].name}'
        )
    cost = {}
    for name, call in (
        ('get_publisher_count', sub.get_publisher_count),
        ('get_publishers_info_by_topic', lambda: node.get_publishers_info_by_topic(TOPIC_COMMAND)),
    ):
        ts = []
        for _ in range(200):
            t = time.perf_counter_ns()
            call()
            ts.append(time.perf_counter_ns() - t)
        cost[name] = statistics.median(ts) / 1e3
        print(f'  {name}: median {cost[name]:.1f} us per call')
    for t, e in live:
        print(f'  at start +{t - t0:.3f} s liveliness_changed {e}')
    for t, e in matched:
        print(f'  at start +{t - t0:.3f} s matched {e}')
    live.clear()
    matched.clear()
    procs[0].send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    while time.monotonic() - t_kill < 1.5:
        rclpy.spin_once(node, timeout_sec=0.02)
    print('after SIGKILL of writer_a:')
    for t, e in live:
        print(f'  +{t - t_kill:.3f} s liveliness_changed {e}')
    for t, e in matched:
        print(f'  +{t - t_kill:.3f} s matched {e}')
    print(f'  publishers matched now: {sub.get_publisher_count()}')
    for p in procs:
        p.kill()
        p.wait()
    node.destroy_node()
    print('the same two-argument callback under the EventsExecutor (what the nodes spin):')
    print('  ' + events_executor_message_info())
    rclpy.shutdown()
    return 0


def events_executor_message_info() -> str:
    """Return what rclpy.experimental.EventsExecutor does with a message-info callback."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64MultiArray

    from nt_event_control.nodes.contract import create_command_publisher
    from nt_event_control.nodes.contract import qos_command_subscription
    from nt_event_control.nodes.contract import TOPIC_COMMAND

    reader = rclpy.create_node('reader_events')
    writer = rclpy.create_node('writer_events')
    got = []
    reader.create_subscription(
        Float64MultiArray,
        TOPIC_COMMAND,
        lambda raw, info: got.append(info),
        qos_command_subscription(0.5),
        raw=True,
    )
    pub = create_command_publisher(writer)
    ex = EventsExecutor()
    ex.add_node(reader)
    ex.add_node(writer)
    try:
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)
        pub.publish(Float64MultiArray(data=[1.0]))
        end = time.monotonic() + 0.5
        while time.monotonic() < end and not got:
            ex.spin_once(timeout_sec=0.02)
        return f'delivered: {got}' if got else 'nothing delivered'
    except Exception as err:  # what the executor raises is the finding
        return f'{type(err).__name__}: {err}'
    finally:
        ex.shutdown()
        reader.destroy_node()
        writer.destroy_node()


if __name__ == '__main__':
    raise SystemExit(main())
