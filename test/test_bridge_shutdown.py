# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge's safe stop runs exactly once on every exit path (issue 16, item 1).

Bridge and simulated board as processes (:mod:`bridge_helpers`): signals in quick
succession, and SIGTERM then SIGINT; the board must end disabled with a zero target, having
received exactly one zero target and one ``ME0`` after the last command, and the bridge must exit
0 without a traceback.  In this process: ``destroy_node`` without ``on_exit`` (twice), and an
exception in a callback (``run_node`` lets it through ``destroy_node``).  Verdicts are on what the
board received and its state, never on a time; bench/bench_bridge_stop.py runs many trials.
"""

import json
import os
import subprocess
import sys
import time

from bridge_helpers import stop_trial
from conftest import CONFIG
from nt_event_control.nodes.bridge_node import BridgeNode
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.runner import make_executor
from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC
import pytest
import rclpy
from ros_helpers import RosContext
from std_msgs.msg import Float64MultiArray


# A simulated board keeps the firmware's 2 kHz loop in a Python thread of this process, and
# the bridge refuses a board whose line rate is off (as it must on hardware): under the
# coverage tracer the board fell to 700-850 lines/s. These run in the pass without it.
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
    dev = SimulatedSimpleFOC(
        SIMPLEFOC_YAML,
        str(tmp_path / 'ttyACM0'),
        overrides={'initial_speed_rpm': 0.0},
        log_path=str(tmp_path / 'wire.jsonl'),
    )
    dev.start()
    node = node_class(
        context=ctx,
        parameter_overrides=[
            rclpy.parameter.Parameter('port', value=dev.link),
            rclpy.parameter.Parameter('autostart', value=True),
            rclpy.parameter.Parameter('configure_attempts', value=100),
            rclpy.parameter.Parameter('wait_for_subscribers', value=0),
            rclpy.parameter.Parameter('reply_timeout_s', value=2.0),
            rclpy.parameter.Parameter('sample_timeout_s', value=10.0),
        ],
    )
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
    rx = [text for _, _, text in dev.wire_log if text != 'ME']
    last = max(i for i, ln in enumerate(rx) if ln == 'M1.500')
    after = last + 1
    return rx[after:]


def test_destroy_node_alone_stops_the_board_once(tmp_path):
    with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
        dev, node = _board_and_node(tmp_path, ctx)
        try:
            ex, driver = _drive(ctx, node, dev)
            driver.destroy_node()
            node.destroy_node()  # no on_exit: the path of an exception out of spin
            node.stop_link()  # and again: nothing more is written
            s = dev.summary()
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
            s = dev.summary()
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
from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC
yaml, link, wire = sys.argv[1:4]
dev = SimulatedSimpleFOC(yaml, link, log_path=wire)
dev.start()
rclpy.init(args=['--ros-args', '--params-file', yaml])
driver = rclpy.create_node('driver')
create_command_publisher(driver)
node = BridgeNode(parameter_overrides=[Parameter('port', value=link),
                                       Parameter('autostart', value=True),
                                       Parameter('configure_attempts', value=100),
                                       Parameter('wait_for_subscribers', value=0)])
end = time.monotonic() + 60.0
while node.link.state != 'running' and time.monotonic() < end:
    time.sleep(0.01)
print(node.link.state, flush=True)
sys.exit(0)  # no on_exit, no destroy_node: the interpreter exits
"""


def test_the_interpreter_exiting_still_stops_the_board_once(tmp_path):
    """The reader is no daemon; threading's exit hook stops it, and it runs the safe stop."""
    link, wire = str(tmp_path / 'ttyACM0'), str(tmp_path / 'wire.jsonl')
    r = subprocess.run(
        [sys.executable, '-c', EXIT_SCRIPT, SIMPLEFOC_YAML, link, wire],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', '')),
    )
    assert r.returncode == 0 and r.stdout.strip() == 'running', (r.stdout, r.stderr[-2000:])
    with open(wire) as fh:
        rx = [json.loads(x)['rx'] for x in fh if '"rx"' in x]
    enabled_at = rx.index('ME1') + 1
    after_enable = [ln for ln in rx[enabled_at:] if ln != 'ME']
    assert after_enable == ['M0.000', 'ME0']
