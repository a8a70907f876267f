# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's safe stop runs exactly once on every exit path.

Bridge and simulated board as processes (:mod:`bridge_helpers`): signals in quick
succession, and SIGTERM then SIGINT; the board must end disabled with a zero target, having
received exactly one zero target and one ``ME0`` after the last command, and the bridge must exit
0 without a traceback.  With the bridge node in this process (the board still a process of its
own): ``destroy_node`` without ``on_exit`` (twice), and an exception in a callback (``run_node``
lets it through ``destroy_node``).  Verdicts are on what the board received and its state, never
on a time; bench/bench_bridge_stop.py runs many trials.
"""

import json
import os
import subprocess
import sys
import time

from bridge_helpers import at_loop_priority  # noqa: F401 (autouse fixture)
from bridge_helpers import BoardProcess
from bridge_helpers import raise_thread_priority
from bridge_helpers import restore_thread_priority
from bridge_helpers import stop_trial
from bridge_helpers import wait_for
from conftest import CONFIG
from nt_event_control.nodes.bridge_node import BridgeNode
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.runner import make_executor
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
import pytest
import rclpy
from ros_helpers import RosContext
from std_msgs.msg import Float64MultiArray


# the board's watchdog widened: these judge the bridge's own safe stop, which a watchdog trip of a
# starved bridge (100 ms by default) would come before
WIDE_WATCHDOG = README_SKETCH.with_values(watchdog_timeout_ms=60000)


# The simulated board keeps the firmware's 2 kHz loop in Python, and the bridge refuses a board
# whose line rate is off (as it must on hardware): under the coverage tracer the board fell to
# 700-850 lines/s. These run in the pass without it.
pytestmark = pytest.mark.realtime


SIMPLEFOC_YAML = f'{CONFIG}/simplefoc.yaml'
ROOT = os.path.dirname(CONFIG)


@pytest.mark.parametrize(
    'signals',
    [('SIGINT', 'SIGINT'), ('SIGTERM', 'SIGINT'), ('SIGINT', 'SIGINT', 'SIGINT')],
    ids=['2xSIGINT', 'SIGTERM+SIGINT', '3xSIGINT'],
)
def test_repeated_signals_never_cut_the_safe_stop_short(tmp_path, signals):
    r = stop_trial(str(tmp_path), signals)
    assert r['driven'], r  # the board was enabled and had 1.5 V before the signals
    assert r['after_last_target'] == ['M0.000', 'ME0'], r  # exactly once
    assert r['board']['enabled'] == 0 and r['board']['target'] == 0.0, r['board']
    assert r['summary'].get('disable_acknowledged') == 'True', r
    assert r['exit_code'] == 0 and not r['traceback'], r
    assert r['safe']


def _board_and_node(tmp_path, ctx, node_class=BridgeNode):
    dev = BoardProcess(
        SIMPLEFOC_YAML,
        str(tmp_path / 'ttyACM0'),
        overrides={'initial_speed_rpm': 0.0},
        log_path=str(tmp_path / 'wire.jsonl'),
        sketch=WIDE_WATCHDOG,
    ).start()
    # the node's reader thread inherits this thread's priority: that of a deployed bridge
    old = raise_thread_priority()
    try:
        node = node_class(
            context=ctx,
            parameter_overrides=[
                rclpy.parameter.Parameter('port', value=dev.link),
                rclpy.parameter.Parameter('autostart', value=True),
                rclpy.parameter.Parameter('configure_attempts', value=100),
                rclpy.parameter.Parameter('wait_for_subscribers', value=0),
                rclpy.parameter.Parameter('reply_timeout_s', value=2.0),
                rclpy.parameter.Parameter('sample_timeout_s', value=10.0),
                rclpy.parameter.Parameter('rate_tolerance', value=0.5),  # not about the rate
            ],
        )
    finally:
        restore_thread_priority(old)
    return dev, node


def _drive(ctx, node, dev, seconds_bound=60.0):
    """Publish 1.5 V until the board has it; return the executor and the publisher's node."""
    driver = rclpy.create_node('driver', context=ctx)
    pub = create_command_publisher(driver)
    ex = make_executor(ctx)
    ex.add_node(node)
    ex.add_node(driver)
    msg = Float64MultiArray()
    msg.data = [1.5]
    end = time.monotonic() + seconds_bound
    while time.monotonic() < end and dev.summary()['target'] != 1.5:
        pub.publish(msg)
        ex.spin_once(timeout_sec=0.01)
    assert dev.summary()['target'] == 1.5 and dev.summary()['enabled'] == 1
    return ex, driver


def _stops(dev):
    """Return what the board received after its last 1.5 V target (no polls, no keep-alives)."""
    rx = [text for text in dev.received() if text not in ('ME', 'W')]
    last = max(i for i, ln in enumerate(rx) if ln == 'M1.500')
    after = last + 1
    return rx[after:]


def _stopped(dev):
    """Wait (a liveness bound) until the board has the safe stop's ME0; return its summary."""
    wait_for(lambda: 'ME0' in _stops(dev))
    return dev.summary()


def test_destroy_node_alone_stops_the_board_once(tmp_path):
    with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
        dev, node = _board_and_node(tmp_path, ctx)
        try:
            ex, driver = _drive(ctx, node, dev)
            driver.destroy_node()
            node.destroy_node()  # no on_exit: the path of an exception out of spin
            node.stop_link()  # and again: nothing more is written
            s = _stopped(dev)
        finally:
            dev.stop()
    assert _stops(dev) == ['M0.000', 'ME0']
    assert s['enabled'] == 0 and s['target'] == 0.0
    assert node.link.state == 'closed' and node.stop_link() is True


class _Raising(BridgeNode):
    """A bridge whose command callback raises after it has written one command."""

    def _on_command(self, msg):
        super()._on_command(msg)
        if self.link.targets_sent:
            raise RuntimeError('a bug in a callback')


def test_an_exception_in_a_callback_still_stops_the_board_once(tmp_path):
    with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
        dev, node = _board_and_node(tmp_path, ctx, _Raising)
        try:
            with pytest.raises(RuntimeError, match='a bug'):
                _drive(ctx, node, dev)
                end = time.monotonic() + 60.0
                while time.monotonic() < end:  # the raise may come with a later command
                    _drive(ctx, node, dev)
            # what run_node's finally does on its way out
            node.destroy_node()
            s = _stopped(dev)
        finally:
            dev.stop()
    assert _stops(dev) == ['M0.000', 'ME0']
    assert s['enabled'] == 0 and s['target'] == 0.0


EXIT_SCRIPT = """
import sys, time
import rclpy
from rclpy.parameter import Parameter
from nt_event_control.nodes.bridge_node import BridgeNode
from nt_event_control.nodes.contract import create_command_publisher
yaml, link = sys.argv[1:3]
rclpy.init(args=['--ros-args', '--params-file', yaml])
driver = rclpy.create_node('driver')
create_command_publisher(driver)
node = BridgeNode(parameter_overrides=[Parameter('port', value=link),
                                       Parameter('autostart', value=True),
                                       Parameter('configure_attempts', value=100),
                                       Parameter('wait_for_subscribers', value=0),
                                       Parameter('rate_tolerance', value=0.5)])
end = time.monotonic() + 60.0
while node.link.state != 'running' and time.monotonic() < end:
    time.sleep(0.01)
print(node.link.state, flush=True)
sys.exit(0)  # no on_exit, no destroy_node: the interpreter exits
"""


def test_the_interpreter_exiting_still_stops_the_board_once(tmp_path):
    """The reader is no daemon; threading's exit hook stops it, and it runs the safe stop."""
    link, wire = str(tmp_path / 'ttyACM0'), str(tmp_path / 'wire.jsonl')
    dev = BoardProcess(SIMPLEFOC_YAML, link, log_path=wire, sketch=WIDE_WATCHDOG).start()
    try:
        r = subprocess.run(
            [sys.executable, '-c', EXIT_SCRIPT, SIMPLEFOC_YAML, link],
            capture_output=True,
            text=True,
            timeout=300,  # a liveness bound
            env=dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', '')),
            preexec_fn=raise_thread_priority,  # a deployed bridge's priority
        )
        assert r.returncode == 0 and r.stdout.strip() == 'running', (r.stdout, r.stderr[-2000:])

        def stopped():  # the board has read the safe stop's lines (waited for: a liveness bound)
            rx = dev.received()  # the last ME1: the first is the current-sense test pulse's
            enabled_at = len(rx) - rx[::-1].index('ME1') if 'ME1' in rx else len(rx)
            return 'ME0' in rx[enabled_at:]

        wait_for(stopped)
    finally:
        dev.stop()
    with open(wire) as fh:
        rx = [json.loads(x)['rx'] for x in fh if '"rx"' in x]
    enabled_at = len(rx) - rx[::-1].index('ME1')  # after the pulse's ME1, the enable's
    after_enable = [ln for ln in rx[enabled_at:] if ln not in ('ME', 'W')]
    assert after_enable == ['M0.000', 'ME0']
