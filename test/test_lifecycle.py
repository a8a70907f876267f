# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
The bridge and the controller as managed nodes.

Transitions are requested as ``ros2 lifecycle set`` does: ``lifecycle_msgs`` ChangeState and
GetState service calls from a client node, all nodes in this process on one spinning executor.
The bridge runs against the simulated SimpleFOC board; after each transition the test asserts
what the board received and its enable state (its own account), never a time:

* configure -> the board configured, motor disabled; activate -> ``ME1``, enabled;
  deactivate -> ``M0.000`` + ``ME0``, disabled; activate again -> enabled; cleanup -> port closed
  (another client can open it exclusively); configure again; shutdown -> disabled, closed;
* transitions from the wrong state are refused (success False, a log line naming the state) and
  the motor is never enabled; activate with the board unplugged after configure is FAILURE, the
  motor never enabled; configure with no board is FAILURE naming the port;
* ``autostart``: the bridge's default is off, the controller's on; a non-bool is refused;
* the controller deactivated publishes no command (counted by an independent subscriber) and
  stops asserting its liveliness; activated again, its next sample fires.
"""

import time

from conftest import CONFIG
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from lifecycle_msgs.srv import GetState
from nt_event_control.nodes.bridge_node import BridgeNode
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import TOPIC_MEASUREMENT
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.runner import make_executor
from nt_event_control.simplefoc import link as L
from nt_event_control.simplefoc.sim.sketch import README_SKETCH
from nt_event_control.simplefoc.sim_device import SimulatedSimpleFOC
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import RosContext
from sensor_msgs.msg import JointState
import serial


SIMPLEFOC_YAML = f'{CONFIG}/simplefoc.yaml'
BOUND_S = 60.0  # liveness bound only: exceeding it means a hang, not slowness


class Operator:
    """A client node that calls /<node>/change_state and get_state, spinning ``executor``."""

    def __init__(self, ctx, executor, node_name):
        self.node = rclpy.create_node('operator', context=ctx)
        executor.add_node(self.node)
        self.ex = executor
        self.change_client = self.node.create_client(ChangeState, f'/{node_name}/change_state')
        self.get = self.node.create_client(GetState, f'/{node_name}/get_state')
        assert self.spin_until(
            lambda: self.change_client.service_is_ready() and self.get.service_is_ready()
        )

    def spin_until(self, cond, bound_s=BOUND_S) -> bool:
        end = time.monotonic() + bound_s
        while time.monotonic() < end:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.01)
        return cond()

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.spin_until(future.done), 'no service response'
        return future.result()

    def change(self, label: str) -> bool:
        """Request the transition ``label`` (as ros2 lifecycle set does); return success."""
        return self._call(
            self.change_client, ChangeState.Request(transition=Transition(label=label))
        ).success

    def set_id(self, transition_id: int) -> bool:
        return self._call(
            self.change_client, ChangeState.Request(transition=Transition(id=transition_id))
        ).success

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label


class Loop:
    """Stand-ins for observer and controller: a joint_states subscriber, a command publisher."""

    def __init__(self, ctx, executor):
        self.node = rclpy.create_node('loop_stand_in', context=ctx)
        self.samples = 0
        self.node.create_subscription(JointState, TOPIC_MEASUREMENT, self._on, QOS_MEASUREMENT)
        self.pub = create_command_publisher(self.node)
        executor.add_node(self.node)

    def _on(self, msg):
        self.samples += 1


def _board(tmp_path):
    dev = SimulatedSimpleFOC(
        SIMPLEFOC_YAML,
        str(tmp_path / 'ttyACM0'),
        overrides={'initial_speed_rpm': 0.0},
        log_path=str(tmp_path / 'wire.jsonl'),
        # widened as the bridge's timeouts are: board and bridge share this process's interpreter
        # (the watchdog's own tests: test_board_watchdog*.py)
        sketch=README_SKETCH.with_values(watchdog_timeout_ms=60000),
    )
    dev.start()
    return dev


def _bridge(ctx, port, **extra):
    values = {
        'port': port,
        'wait_for_subscribers': 1,
        'reply_timeout_s': 2.0,  # a starved simulated board answers late
        'sample_timeout_s': 10.0,
        'boot_timeout_s': 3.0,
        'configure_attempts': 100,  # a starved simulated board fails the line-rate check
        # the simulated board's load schedule starts at the first ME1, the configure pulse's: by
        # a later configure the load has spun the coasting motor and the pulse waits for rest
        'current_sense_test_a': 0.0,
        **extra,
    }
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return BridgeNode(context=ctx, parameter_overrides=overrides)


# the current-sense test pulse of every configuration: R_s x 1 A, then off (doc/board_watchdog.md)
PULSE = ['M0.360', 'ME1', 'M0.000', 'ME0']


def _rx(dev):
    """Lines the board received (polls ``ME``, keep-alives ``W``, test pulses left out)."""
    lines = [text for _, _, text in dev.wire_log if text not in ('ME', 'W')]
    out, i = [], 0
    while i < len(lines):
        if lines[i:i + len(PULSE)] == PULSE:
            i += len(PULSE)
            continue
        out.append(lines[i])
        i += 1
    return out


def _enable_lines(lines):
    return [ln for ln in lines if ln in ('ME0', 'ME1')]


def _can_open_exclusively(path) -> bool:
    try:
        port = serial.Serial(path, 115200, timeout=0, exclusive=True)
    except (serial.SerialException, OSError):
        return False
    port.close()
    return True


# the simulated board's 2 kHz loop runs in this process (the bridge refuses a slow board)
realtime = pytest.mark.realtime


@realtime
def test_bridge_walks_the_lifecycle_and_enables_the_motor_only_when_active(tmp_path):
    dev = _board(tmp_path)
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            ex = make_executor(ctx)
            bridge = _bridge(ctx, dev.link)
            ex.add_node(bridge)
            op = Operator(ctx, ex, 'bridge')
            loop = Loop(ctx, ex)
            try:
                assert op.state() == 'unconfigured'
                assert not bridge.get_parameter('autostart').value  # off by default
                assert dev.summary()['opens'] == 0 and _rx(dev) == []  # the port is not opened

                assert op.change('configure') and op.state() == 'inactive'
                assert bridge.link.state == L.CONFIGURED
                configured = _rx(dev)
                assert 'ME1' not in configured and configured.count('ME0') >= 1
                assert dev.summary()['enabled'] == 0
                # inactive: the stand-ins are there, yet nothing is enabled and nothing published
                assert not op.spin_until(lambda: dev.summary()['enabled'] == 1, 1.0)
                assert loop.samples == 0 and 'ME1' not in _rx(dev)

                assert op.change('activate') and op.state() == 'active'
                assert op.spin_until(lambda: dev.summary()['enabled'] == 1)
                assert op.spin_until(lambda: loop.samples > 0)
                n_configured = len(configured)
                assert _enable_lines(_rx(dev)[n_configured:]) == ['ME1']
                msg = loop.pub.msg_type()
                msg.data = [1.5]
                assert op.spin_until(
                    lambda: loop.pub.publish(msg) or dev.summary()['target'] == 1.5
                )

                before = len(_rx(dev))
                assert op.change('deactivate') and op.state() == 'inactive'
                assert op.spin_until(lambda: dev.summary()['enabled'] == 0)
                rx = _rx(dev)
                after = 1 + max(i for i, ln in enumerate(rx) if ln == 'M1.500')
                assert rx[after:] == ['M0.000', 'ME0'], rx[after:]  # exactly
                assert dev.summary()['target'] == 0.0
                samples = loop.samples
                sent = bridge.link.targets_sent
                loop.pub.publish(msg)  # dropped while inactive: never written
                assert op.spin_until(lambda: bridge.commands_inactive >= 1)
                assert bridge.link.targets_sent == sent and 'ME1' not in _rx(dev)[before:]
                assert dev.summary()['enabled'] == 0
                op.spin_until(lambda: False, 0.3)  # samples in flight arrive
                samples = loop.samples
                op.spin_until(lambda: False, 0.3)
                assert loop.samples == samples  # no samples while inactive

                assert op.change('activate') and op.state() == 'active'  # and again
                assert op.spin_until(lambda: dev.summary()['enabled'] == 1)
                assert _enable_lines(_rx(dev)[before:]) == ['ME0', 'ME1']
                assert op.change('deactivate') and op.spin_until(
                    lambda: dev.summary()['enabled'] == 0
                )

                assert op.change('cleanup') and op.state() == 'unconfigured'
                assert bridge.link.state == L.CLOSED and dev.summary()['enabled'] == 0
                assert _can_open_exclusively(dev.link)  # the bridge closed the port

                opens = dev.summary()['opens']
                assert op.change('configure') and op.state() == 'inactive'  # again after cleanup
                assert dev.summary()['opens'] > opens and dev.summary()['enabled'] == 0
                assert op.change('activate') and op.spin_until(
                    lambda: dev.summary()['enabled'] == 1
                )
                before = len(_rx(dev))
                assert op.change('shutdown') and op.state() == 'finalized'
                s = dev.summary()
                assert s['enabled'] == 0 and s['target'] == 0.0
                assert _rx(dev)[before:][-2:] == ['M0.000', 'ME0']
                assert bridge.link.state == L.CLOSED and _can_open_exclusively(dev.link)
                assert bridge.finished  # the runner ends the process
                assert not op.change('activate')  # finalized: nothing more
                assert dev.summary()['enabled'] == 0
            finally:
                bridge.destroy_node()
    finally:
        dev.stop()


@realtime
def test_bridge_refuses_transitions_from_the_wrong_state_and_never_enables(tmp_path):
    dev = _board(tmp_path)
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            ex = make_executor(ctx)
            bridge = _bridge(ctx, dev.link)
            ex.add_node(bridge)
            op = Operator(ctx, ex, 'bridge')
            Loop(ctx, ex)
            errors = []
            log = bridge.get_logger()
            log_error = log.error
            log.error = lambda text, **kw: errors.append(text) or log_error(text, **kw)
            try:
                assert not op.change('activate')  # unconfigured
                assert not op.set_id(Transition.TRANSITION_DEACTIVATE)
                assert not op.change('cleanup')
                assert not op.change('no_such_transition')
                assert op.state() == 'unconfigured'  # the node is still there and answers
                assert len(errors) == 4
                assert errors[0].startswith(
                    "transition 'activate' refused: not possible from state 'unconfigured' "
                    '(possible: configure, shutdown)'
                ), errors[0]
                assert "transition 'deactivate' refused" in errors[1]
                assert dev.summary()['opens'] == 0 and _rx(dev) == []  # nothing was sent

                assert op.change('configure')
                assert not op.change('configure')  # twice
                assert not op.change('deactivate')  # not active
                assert op.state() == 'inactive'
                assert op.change('activate')
                assert op.spin_until(lambda: dev.summary()['enabled'] == 1)
                assert not op.change('activate') and not op.change('cleanup')  # active
                assert op.state() == 'active' and dev.summary()['enabled'] == 1
            finally:
                bridge.destroy_node()
            assert dev.summary()['enabled'] == 0  # destroy_node: the safe stop
    finally:
        dev.stop()


@realtime
def test_bridge_activate_with_the_board_unplugged_fails_and_never_enables(tmp_path):
    dev = _board(tmp_path)
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            ex = make_executor(ctx)
            bridge = _bridge(ctx, dev.link)
            ex.add_node(bridge)
            op = Operator(ctx, ex, 'bridge')
            Loop(ctx, ex)
            try:
                assert op.change('configure')
                dev.unplug()  # the cable is pulled while inactive
                assert op.spin_until(lambda: bridge.link.state == L.DISCONNECTED)
                assert not op.change('activate')
                assert op.state() == 'inactive'
                assert 'ME1' not in _rx(dev) and dev.summary()['enabled'] == 0
                assert bridge.link.connections == 0 and not bridge.active
            finally:
                bridge.destroy_node()
    finally:
        dev.stop()


@realtime
def test_bridge_configure_without_a_board_fails_naming_the_port(tmp_path):
    port = str(tmp_path / 'no_such_board')
    with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
        ex = make_executor(ctx)
        bridge = _bridge(ctx, port)
        ex.add_node(bridge)
        op = Operator(ctx, ex, 'bridge')
        try:
            assert not op.change('configure')
            assert op.state() == 'unconfigured'
            assert bridge.configure_failure.startswith(f'cannot open {port}')
            assert bridge.link.state == L.CLOSED
            s = bridge.diagnostics.publish()
            assert s.message.startswith(f'configure failed: cannot open {port}')
            assert not op.change('activate')  # still unconfigured
        finally:
            bridge.destroy_node()


@realtime
def test_bridge_configure_with_a_silent_board_fails(tmp_path):
    """A pty nobody answers on: no reply to @3 within boot_timeout_s."""
    dev = SimulatedSimpleFOC(SIMPLEFOC_YAML, str(tmp_path / 'ttyACM0'))
    dev.plug()  # plugged, but its loop never runs: the board does not answer
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            ex = make_executor(ctx)
            bridge = _bridge(ctx, dev.link, boot_timeout_s=0.5, configure_attempts=2)
            ex.add_node(bridge)
            op = Operator(ctx, ex, 'bridge')
            try:
                assert not op.change('configure')
                assert op.state() == 'unconfigured'
                assert 'no answer to' in bridge.configure_failure
                assert bridge.link.connect_failures == 2  # configure_attempts
                assert bridge.link.state == L.CLOSED and bridge.link.motor_enabled is False
            finally:
                bridge.destroy_node()
    finally:
        dev.stop()


@realtime
def test_bridge_autostart_parameter(tmp_path):
    dev = _board(tmp_path)
    try:
        with RosContext(params_file=SIMPLEFOC_YAML) as ctx:
            with pytest.raises(StartupError, match="parameter 'autostart': must be true or false"):
                _bridge(ctx, dev.link, autostart='yes')
            with pytest.raises(StartupError, match="parameter 'configure_attempts': must be an"):
                _bridge(ctx, dev.link, configure_attempts=0)
            ex = make_executor(ctx)
            loop = Loop(ctx, ex)
            bridge = _bridge(ctx, dev.link, autostart=True)  # configured and active when built
            ex.add_node(bridge)
            try:
                op = Operator(ctx, ex, 'bridge')
                assert op.state() == 'active'
                assert op.spin_until(lambda: dev.summary()['enabled'] == 1)
                assert op.spin_until(lambda: loop.samples > 0)
                assert _enable_lines(_rx(dev))[-1] == 'ME1'
            finally:
                bridge.destroy_node()
            assert dev.summary()['enabled'] == 0
    finally:
        dev.stop()


# ---- the controller -----------------------------------------------------------------------------


def test_controller_is_active_by_default_and_stops_commanding_while_inactive():
    """Lockstep, in-process: no command while inactive, the first sample after activate fires."""
    from nt_event_control.nodes.contract import QOS_DECIDED
    from nt_event_control.nodes.contract import TOPIC_DECIDED
    from nt_event_control.nodes.sim_main import build_nodes
    from ros_helpers import SHORT
    from std_msgs.msg import UInt64MultiArray

    with RosContext(SHORT) as ctx:
        plant, observer, controller, counter_node, counter = build_nodes(context=ctx)
        ex = make_executor(ctx)
        for n in (plant, observer, controller, counter_node):
            ex.add_node(n)
        decided = []  # [k, triggers] as the plant sees them
        counter_node.create_subscription(
            UInt64MultiArray, TOPIC_DECIDED, lambda m: decided.append(tuple(m.data)), QOS_DECIDED
        )
        op = Operator(ctx, ex, 'controller')
        try:
            assert controller.get_parameter('autostart').value and op.state() == 'active'
            assert op.spin_until(lambda: plant.k >= 1500)
            assert op.change('deactivate') and op.state() == 'inactive'
            commands_off = controller.totals['commands']
            assert op.spin_until(lambda: plant.k >= 3000)  # the lockstep plant is not stalled
            assert controller.totals['commands'] == commands_off
            assert not op.change('deactivate')  # twice: refused
            assert op.change('activate') and op.state() == 'active'
            k_on = controller.active_from_k - 1  # the last sample taken in while inactive
            k_off = k_on - controller.inactive_samples  # the last sample decided before
            assert controller.inactive_samples >= 1000
            assert op.spin_until(lambda: plant.finished)
            assert op.spin_until(lambda: counter.count >= controller.trigger_count)
            assert op.spin_until(lambda: len(decided) >= plant.k + 1)
        finally:
            for n in (plant, observer, controller, counter_node):
                n.destroy_node()
    by_k = dict(decided)
    assert sorted(by_k) == list(range(plant.k + 1))  # every sample acknowledged once
    inactive = [by_k[k] for k in range(k_off, k_on + 1)]
    assert len(set(inactive)) == 1  # no trigger while inactive (k_off: the last active one)
    assert by_k[k_on + 1] == by_k[k_on] + 1  # the first active sample fires
    # count equality still holds: triggers == messages received == messages seen
    assert controller.trigger_count == plant.commands_received == counter.count


def test_deactivated_controller_stops_asserting_its_liveliness():
    """A reader in another participant sees the publisher lost, then alive again."""
    from nt_event_control.nodes.contract import qos_command_subscription
    from nt_event_control.nodes.contract import TOPIC_COMMAND
    from nt_event_control.nodes.controller_node import ControllerNode
    from rclpy.event_handler import SubscriptionEventCallbacks
    from std_msgs.msg import Float64MultiArray

    with RosContext() as ctx, RosContext() as other:
        controller = ControllerNode(context=ctx)
        ex = make_executor(ctx)
        ex.add_node(controller)
        op = Operator(ctx, ex, 'controller')
        watcher = rclpy.create_node('watcher', context=other)
        alive = []
        watcher.create_subscription(
            Float64MultiArray,
            TOPIC_COMMAND,
            lambda m: None,
            qos_command_subscription(1.0),
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=lambda info: alive.append(info.alive_count)
            ),
        )
        ex_other = make_executor(other)
        ex_other.add_node(watcher)

        def spin_both(cond):
            return op.spin_until(lambda: ex_other.spin_once(timeout_sec=0.01) or cond())

        try:
            assert spin_both(lambda: alive[-1:] == [1])
            assert op.change('deactivate')
            assert spin_both(lambda: alive[-1:] == [0])  # lost: no assertion while inactive
            assert op.change('activate')
            assert spin_both(lambda: alive[-1:] == [1])
            assert alive == [1, 0, 1]
        finally:
            watcher.destroy_node()
            controller.destroy_node()


def test_controller_autostart_off_waits_unconfigured():
    from nt_event_control.nodes.controller_node import ControllerNode

    with RosContext() as ctx:
        controller = ControllerNode(
            context=ctx, parameter_overrides=[Parameter('autostart', value=False)]
        )
        try:
            ex = make_executor(ctx)
            ex.add_node(controller)
            op = Operator(ctx, ex, 'controller')
            assert op.state() == 'unconfigured' and not controller.active
            assert not op.change('activate')
            assert op.change('configure') and op.change('activate') and controller.active
        finally:
            controller.destroy_node()
