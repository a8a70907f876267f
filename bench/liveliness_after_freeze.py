# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
How long DDS takes to report a killed u_q_command writer, after a freeze or not (not a test).

    python bench/liveliness_after_freeze.py [--trials 20] [--busy]
        [--measurement-hz 100] [--reader-udp-only] [--writer-udp-only]

A reader in this process (the u_q_command QoS of the contract, a liveliness event callback and
nothing else: no plant, no executor work) and, per trial, a writer in a fresh process (only
``contract.create_command_publisher``: liveliness asserted every lease / 3, no message sent).
Two kinds of trial, interleaved:

* ``kill``: the writer is alive for 1 s, then SIGKILL;
* ``freeze+kill``: alive 1 s, SIGSTOP until the reader reports the loss, SIGCONT until it reports
  the writer alive again, 0.5 s, then SIGKILL.

``--measurement-hz F``: this process also publishes a measurement at F Hz (reliable, the
joint_states QoS, from a timer) to a subscriber in the writer's process, as the plant does to the
controller; the longest gap between two of those timer calls from the SIGKILL to the reported
loss is the *stall* (a synchronous publish that cannot finish holds up the whole process).
``--reader-udp-only`` / ``--writer-udp-only``: that side without Fast DDS's shared-memory
transport (``config/fastdds_udp_localhost.xml`` with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT);
otherwise LOCALHOST (shared memory + UDP).

Reported per kind: the time from the SIGKILL to the reader's liveliness-lost event (lease 0.25 s
offered, 0.5 s requested), median, max, and the trials above 1 s; with measurements, the stall
median and max.  ``--busy`` runs two busy loops beside it (one per core).  Run it inside
a private network namespace.  The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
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
UDP_ONLY_PROFILE = os.path.join(ROOT, 'config', 'fastdds_udp_localhost.xml')
MEASUREMENT_TOPIC = 'liveliness_bench_measurement'

WRITER = """
import sys, rclpy
sys.path.insert(0, {root!r})
from nt_event_control.nodes.contract import create_command_publisher
rclpy.init()
node = rclpy.create_node('liveliness_writer')
create_command_publisher(node)
if {measure!r}:
    from std_msgs.msg import Float64MultiArray
    from nt_event_control.nodes.contract import QOS_MEASUREMENT
    node.create_subscription(Float64MultiArray, {topic!r}, lambda m: None, QOS_MEASUREMENT)
print('up', flush=True)
rclpy.spin(node)
"""


def transport_env(udp_only: bool) -> dict:
    """Return the environment of one side: shared memory + UDP, or UDP on 127.0.0.1 only."""
    if udp_only:
        return {
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
            'FASTRTPS_DEFAULT_PROFILES_FILE': UDP_ONLY_PROFILE,
        }
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--trials', type=int, default=20, help='trials of each kind')
    ap.add_argument('--busy', action='store_true', help='two busy loops beside it')
    ap.add_argument('--lease', type=float, default=0.5, help="the reader's requested lease [s]")
    ap.add_argument(
        '--measurement-hz',
        type=float,
        default=0.0,
        help='publish a measurement to the writer process at this rate [Hz] (0: none)',
    )
    ap.add_argument('--reader-udp-only', action='store_true', help='this process without SHM')
    ap.add_argument('--writer-udp-only', action='store_true', help='the writer without SHM')
    a = ap.parse_args(argv)
    if a.trials < 1:
        ap.error(f'--trials must be >= 1, got {a.trials}')
    if not (a.measurement_hz == 0.0 or 1.0 <= a.measurement_hz <= 20000.0):
        ap.error(f'--measurement-hz must be 0 or in [1, 20000] Hz, got {a.measurement_hz}')
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE'):
        os.environ.pop(key, None)  # each side gets exactly its own choice
    os.environ.update(transport_env(a.reader_udp_only))
    writer_env = dict(os.environ, **transport_env(a.writer_udp_only))
    if not a.writer_udp_only:
        writer_env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)

    from nt_event_control.nodes.contract import QOS_COMMAND
    from nt_event_control.nodes.contract import QOS_MEASUREMENT
    from nt_event_control.nodes.runner import make_executor
    import rclpy
    from rclpy.duration import Duration
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    events = []  # (time.monotonic(), alive_count)
    rclpy.init()
    node = rclpy.create_node('liveliness_reader')
    qos = QoSProfile(
        history=QOS_COMMAND.history,
        depth=QOS_COMMAND.depth,
        reliability=QOS_COMMAND.reliability,
        durability=QOS_COMMAND.durability,
        liveliness=QOS_COMMAND.liveliness,
        liveliness_lease_duration=Duration(seconds=a.lease),
    )
    node.create_subscription(
        Float64MultiArray,
        'u_q_command',
        lambda m: None,
        qos,
        event_callbacks=SubscriptionEventCallbacks(
            liveliness=lambda info: events.append((time.monotonic(), info.alive_count))
        ),
    )
    ticks = []  # time.monotonic() of the measurement timer's calls in the current trial
    if a.measurement_hz:
        pub = node.create_publisher(Float64MultiArray, MEASUREMENT_TOPIC, QOS_MEASUREMENT)
        msg = Float64MultiArray(data=[0.0] * 8)

        def on_tick():
            ticks.append(time.monotonic())
            pub.publish(msg)

        node.create_timer(1.0 / a.measurement_hz, on_tick)
    ex = make_executor()
    ex.add_node(node)

    def stall_between(t_from, t_to):
        inside = [t for t in ticks if t_from <= t <= t_to]
        return max((b - a for a, b in zip(inside, inside[1:])), default=None)

    def spin_until(cond, timeout):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        return cond()

    def alive_count():
        return events[-1][1] if events else 0

    busy = []
    if a.busy:
        busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    results = {'kill': [], 'freeze+kill': []}
    stalls = {'kill': [], 'freeze+kill': []}
    failures = []
    try:
        for i in range(a.trials):
            for kind in ('kill', 'freeze+kill'):
                script = WRITER.format(
                    root=ROOT, measure=bool(a.measurement_hz), topic=MEASUREMENT_TOPIC
                )
                proc = subprocess.Popen(
                    [sys.executable, '-c', script],
                    env=writer_env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.DEVNULL,
                    text=True,
                )
                try:
                    proc.stdout.readline()
                    if not spin_until(lambda: alive_count() > 0, 60.0):
                        failures.append(f'{kind} {i}: never alive')
                        continue
                    spin_until(lambda: False, 1.0)
                    if kind == 'freeze+kill':
                        os.kill(proc.pid, signal.SIGSTOP)
                        if not spin_until(lambda: alive_count() == 0, 30.0):
                            failures.append(f'{kind} {i}: no loss after SIGSTOP')
                        os.kill(proc.pid, signal.SIGCONT)
                        if not spin_until(lambda: alive_count() > 0, 30.0):
                            failures.append(f'{kind} {i}: not alive again after SIGCONT')
                            continue
                        spin_until(lambda: False, 0.5)
                    ticks.clear()
                    t_kill = time.monotonic()
                    proc.kill()
                    if spin_until(lambda: alive_count() == 0, 30.0):
                        t_lost = next(t for t, n in reversed(events) if n == 0)
                        results[kind].append(round(t_lost - t_kill, 3))
                        stall = stall_between(t_kill, t_lost)
                        if stall is not None:
                            stalls[kind].append(round(stall, 3))
                    else:
                        failures.append(f'{kind} {i}: no loss within 30 s of the SIGKILL')
                finally:
                    if proc.poll() is None:
                        proc.kill()
                    proc.wait()
                print(
                    f'trial {i + 1} {kind}: loss {results[kind][-1:]} s, '
                    f'stall {stalls[kind][-1:]} s',
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        for b in busy:
            b.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    for kind, ts in results.items():
        if ts:
            late = [t for t in ts if t > 1.0]
            med = statistics.median(ts)
            print(
                f'{kind:12s}: {len(ts)} trials, SIGKILL -> loss reported median {med:.3f} s, '
                f'max {max(ts):.3f} s, above 1 s: {len(late)} {late}'
            )
        if stalls[kind]:
            print(
                '              measurement loop stall after the SIGKILL: median '
                f'{statistics.median(stalls[kind]):.3f} s, max {max(stalls[kind]):.3f} s '
                f'(timer period {1.0 / a.measurement_hz:.3f} s)'
            )
    setup = {
        'lease_s': a.lease,
        'busy': a.busy,
        'measurement_hz': a.measurement_hz,
        'reader_udp_only': a.reader_udp_only,
        'writer_udp_only': a.writer_udp_only,
    }
    print(json.dumps(dict(setup, results=results, stalls_s=stalls, failures=failures)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
