# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
/diagnostics of plant, observer, controller and bridge: an injected fault, and back to OK.

Three faults, each seen by a subscriber of ``/diagnostics`` in this process:

* NaN measurements: ``observer: estimates`` and ``controller: control`` go to WARN with the
  cause (``non_finite``) and back to OK once good samples flow again;
* a killed controller process: ``plant: drive`` goes to WARN (liveliness loss, 0 V applied),
  and back to OK when a new controller process sends;
* an unplugged simulated board: ``bridge: serial link`` (hardware_id = the port) goes to ERROR
  (board disconnected), and back to OK after the replug, on a second connection; its stamps stay
  on ROS time and only go forward across the reconnect.

Everything is judged on states and their order (a wait is a hang guard, never a verdict).  The
providers' levels are also checked one by one, without spinning (``publish()`` returns the
status it sent).
"""

import math
import os
import time

from bridge_helpers import board_process
from bridge_helpers import bridge_process
from bridge_helpers import NO_LOAD
from bridge_helpers import SIMPLEFOC_YAML
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import ControllerProcess
from fault_helpers import Domain
from fault_helpers import raise_priority
from fault_helpers import restore_priority
from nt_event_control.nodes.contract import create_command_publisher
from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import sample_index
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.contract import stamp_to_ns
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.diagnostics import Level
from nt_event_control.nodes.diagnostics import QOS_DIAGNOSTICS
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.parameters import StartupError
from nt_event_control.nodes.parameters import unused_overrides
from nt_event_control.nodes.plant_node import PlantNode
from nt_event_control.nodes.timeline import ROS_TIME_FROM_NS
from nt_event_control.nodes.timeline import SampleGrid
import pytest
import rclpy
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


FS = 20000.0
HANG_S = 60.0  # a liveness bound: exceeding it is a hang, not slowness
PERIOD = ['-p', 'diagnostics_period_s:=0.2']
BRIDGE_FS = 500.0  # Hz: the simulated board's 20 kHz loop, a line every 40 calls
W0 = 500 * math.pi / 30  # rad/s, the file's initial reference
QUIET = {  # a paced loop with nothing to do: event-triggered silence after the start
    'duration_s': 3.0,
    'time_mode': 'paced',
    'real_time_factor': 0.005,
    'speed_noise_rpm': 0.0,
    'current_noise_a': 0.0,
    'reference_times_s': [0.0],
    'reference_speed_rpm': [500.0],
    'load_times_s': [0.0],
    'load_torque_nm': [0.0],
    'initial_speed_rpm': 500.0,
}


def level_of(status) -> Level:
    return Level(status.level[0] if isinstance(status.level, bytes) else status.level)


class Statuses:
    """Every DiagnosticStatus seen on /diagnostics, by name, in arrival order."""

    def __init__(self, dom):
        self.node = dom.add(rclpy.create_node('diagnostics_listener', context=dom.context))
        self.by_name = {}
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_array, QOS_DIAGNOSTICS
        )

    def _on_array(self, msg):
        for s in msg.status:
            self.by_name.setdefault(s.name, []).append(s)

    def last(self, name):
        seen = self.by_name.get(name)
        return seen[-1] if seen else None

    def count(self, name):
        return len(self.by_name.get(name, []))

    def is_(self, name, level, text='', after=0):
        """Return whether a status of ``name`` after the first ``after`` is ``level`` (+ text)."""
        return any(
            level_of(s) == level and text in s.message for s in self.by_name.get(name, [])[after:]
        )

    def levels(self, name):
        """Return the levels of ``name`` in order, repeats merged."""
        out = []
        for s in self.by_name.get(name, []):
            if not out or out[-1] != level_of(s):
                out.append(level_of(s))
        return out


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def print_transitions(seen, name, keys=()):
    """Print each change of level or message of ``name`` (the README's fault table)."""
    last = None
    for s in seen.by_name.get(name, []):
        now = (level_of(s).name, s.message)
        if now != last:
            v = values(s)
            shown = ', '.join(f'{k}={v.get(k)}' for k in keys)
            print(f'{name} [{s.hardware_id}]: {now[0]} {now[1]!r} {shown}')
            last = now


# ---- NaN measurements: observer and controller ------------------------------------------------


class MeasurementSource:
    """
    Plays the plant: publishes joint_states of a motor at 500 rpm, one sample at a time.

    It listens on u_q_command as a plant does: the controller takes no measurement while nobody
    is matched there.
    """

    def __init__(self, dom):
        self.node = dom.add(rclpy.create_node('source', context=dom.context))
        self.pub = self.node.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        self.commands = 0
        self.node.create_subscription(
            Float64MultiArray, 'u_q_command', self._on_command, QOS_COMMAND
        )
        self.k = 0

    def _on_command(self, msg):
        self.commands += 1

    def send(self, speed=W0, i_q=0.0):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(sample_ns(self.k, FS), 10**9)
        m.name = ['motor', 'motor_u_q']
        m.position = [0.0, math.nan]
        m.velocity = [speed, math.nan]
        m.effort = [i_q, 1.3]
        self.pub.publish(m)
        self.k += 1


def test_nan_measurements_turn_observer_and_controller_to_warn_and_back_to_ok():
    dom = Domain(QUIET, extra=PERIOD)
    try:
        dom.add(ObserverNode(context=dom.context))
        controller = dom.add(ControllerNode(context=dom.context))
        src = MeasurementSource(dom)
        seen = Statuses(dom)
        obs_name, ctrl_name = 'observer: estimates', 'controller: control'
        assert dom.spin_until(
            lambda: (
                src.pub.get_subscription_count() >= 2
                and controller.pub_cmd.get_subscription_count() >= 1
                and seen.count(ctrl_name)
            ),
            HANG_S,
        )
        assert level_of(seen.last(ctrl_name)) == Level.STALE
        assert seen.last(ctrl_name).message == 'waiting for joint_states and disturbance_estimates'

        def feed(n, **kw):
            for _ in range(n):
                k = src.k
                src.send(**kw)
                if 'speed' not in kw:  # a good sample: wait until it is decided on
                    assert dom.spin_until(lambda k=k: controller.last_k == k, HANG_S)

        def good_until_ok():
            """Feed good samples until both statuses published after now are OK."""
            n = {name: seen.count(name) for name in (obs_name, ctrl_name)}
            end = time.monotonic() + HANG_S
            while time.monotonic() < end:
                feed(5)
                dom.spin_for(0.02)
                if all(seen.is_(name, Level.OK, '', n[name]) for name in n):
                    return
            raise AssertionError((seen.last(obs_name), seen.last(ctrl_name)))

        good_until_ok()
        n_obs, n_ctrl = seen.count(obs_name), seen.count(ctrl_name)
        triggers = controller.trigger_count
        feed(3, speed=math.nan)  # rejected by both, nothing decided
        assert dom.spin_until(
            lambda: (
                seen.is_(obs_name, Level.WARN, 'non_finite=3', n_obs)
                and seen.is_(ctrl_name, Level.WARN, 'non_finite=3', n_ctrl)
            ),
            HANG_S,
        ), (seen.last(obs_name), seen.last(ctrl_name))
        assert controller.trigger_count == triggers
        warn = [s for s in seen.by_name[ctrl_name][n_ctrl:] if level_of(s) == Level.WARN][0]
        assert values(warn)['rejected non_finite'] == '3'
        assert warn.message.startswith('rejected 3 input message(s) in the last period')
        good_until_ok()
        for name in (obs_name, ctrl_name):
            assert seen.levels(name)[-3:] == [Level.OK, Level.WARN, Level.OK], seen.levels(name)
            assert values(seen.last(name))['rejected non_finite'] == '3'  # the total stays
            assert seen.last(name).hardware_id == 'none'
        assert seen.last(ctrl_name).message == 'tracking'
        assert seen.last(obs_name).message == 'estimating'
        print_transitions(seen, obs_name, ('samples', 'rejected non_finite'))
        print_transitions(seen, ctrl_name, ('triggers', 'rejected non_finite'))
    finally:
        dom.close()


# ---- killed controller: the plant -------------------------------------------------------------


def test_killed_controller_turns_the_plant_to_warn_and_a_new_one_back_to_ok(tmp_path):
    priority = raise_priority()
    dom = Domain(dict(QUIET, command_lease_s=0.5), extra=PERIOD)
    procs = []
    try:
        procs.append(ControllerProcess(dom, tmp_path, 'controller1', udp_only=True, nice=True))
        plant = dom.add(PlantNode(context=dom.context))
        dom.add(ObserverNode(context=dom.context))
        seen = Statuses(dom)
        name = 'plant: drive'
        assert dom.spin_until(
            lambda: plant.commands_received >= 1 and seen.is_(name, Level.OK, 'running'), HANG_S
        ), 'loop did not start:\n' + procs[0].output()
        # the controller in the other process reports too, under its stable name
        assert dom.spin_until(lambda: seen.count('controller: control') > 0, HANG_S)
        n = seen.count(name)
        procs[0].kill()
        assert dom.spin_until(lambda: seen.is_(name, Level.WARN, 'controller lost', n), HANG_S)
        # the status that says so (an earlier WARN may be another one: a lag while the lease ran)
        warn = next(
            s
            for s in seen.by_name[name][n:]
            if level_of(s) == Level.WARN and 'controller lost' in s.message
        )
        assert values(warn)['controller alive'] == 'false'
        assert values(warn)['liveliness losses'] == '1'
        assert values(warn)['u_q in force [V]'] == '0'
        assert warn.hardware_id == 'simulated_pmsm'
        n = seen.count(name)
        received = plant.commands_received
        procs.append(ControllerProcess(dom, tmp_path, 'controller2', udp_only=True, nice=True))
        assert dom.spin_until(
            lambda: plant.commands_received > received and seen.is_(name, Level.OK, '', n),
            HANG_S,
        ), 'no OK after the new controller:\n' + procs[1].output()
        # judged on the first OK after the new controller: a later status may rightly be WARN
        # again (a starved controller lagging or losing its lease), which is not this test's point
        back = next(s for s in seen.by_name[name][n:] if level_of(s) == Level.OK)
        assert values(back)['controller alive'] == 'true'
        assert values(back)['liveliness losses'] == '1'
        print_transitions(
            seen, name, ('controller alive', 'liveliness losses', 'u_q in force [V]')
        )
    finally:
        for p in procs:
            p.kill()
        dom.close()
        restore_priority(priority)


# ---- unplugged board: the bridge --------------------------------------------------------------


def test_unplugged_board_turns_the_bridge_to_error_and_back_to_ok(tmp_path):
    link = str(tmp_path / 'ttyACM0')
    # an unplug shorter than the board's watchdog timeout: the board did not stop by itself, so
    # the bridge reconnects (a longer one latches: test_board_watchdog_faults.py)
    board = board_process(
        link,
        str(tmp_path / 'wire.jsonl'),
        '--set',
        'initial_speed_rpm=0.0',
        *NO_LOAD,
        '--sketch',
        'watchdog_timeout_ms=60000',
    )
    bridge = None
    # the bridge process inherits this process's ROS_DOMAIN_ID (ros_helpers): the same domain
    dom = Domain(
        {}, extra=['--params-file', SIMPLEFOC_YAML], domain_id=int(os.environ['ROS_DOMAIN_ID'])
    )
    try:
        with open(tmp_path / 'bridge.log', 'w') as log:
            bridge = bridge_process(
                link,
                log,
                '-p',
                'bridge:diagnostics_period_s:=0.2',
                # 500 lines/s rather than 2000: the test judges states, and a busy machine
                # keeps up with this rate (the lag and timeouts would rightly show as WARN)
                '-p',
                f'bridge:sample_rate_hz:={BRIDGE_FS}',
                '-p',
                'bridge:monitor_downsample:=40',
                '-p',
                'bridge:wait_for_subscribers:=0',
                '-p',
                'bridge:reconnect_backoff_max_s:=0.4',
                '-p',
                'bridge:reply_timeout_s:=5.0',  # a starved simulated board answers late
                '-p',
                'bridge:sample_timeout_s:=30.0',
            )
        driver = dom.add(rclpy.create_node('driver', context=dom.context))
        create_command_publisher(driver)  # the bridge enables once a controller is there
        stamps = []  # (connection seen by this test, stamp ns)
        driver.create_subscription(
            JointState,
            'joint_states',
            lambda m: stamps.append(stamp_to_ns(m.header.stamp)),
            QOS_MEASUREMENT,
        )
        seen = Statuses(dom)
        name = 'bridge: serial link'

        def log_text():
            return open(tmp_path / 'bridge.log').read()[-3000:]

        t_start = rclpy.clock.Clock().now().nanoseconds
        assert dom.spin_until(lambda: seen.is_(name, Level.OK, 'running'), HANG_S), log_text()
        assert dom.spin_until(lambda: len(stamps) > 50, HANG_S), log_text()
        assert seen.last(name).hardware_id == link
        n = seen.count(name)
        connections = int(values(seen.last(name))['connections'])
        board.stdin.write('unplug\n')  # the driver keeps spinning (its liveliness)
        board.stdin.flush()
        assert dom.spin_until(
            lambda: seen.is_(name, Level.ERROR, 'board disconnected', n), HANG_S
        ), log_text()
        err = [s for s in seen.by_name[name][n:] if level_of(s) == Level.ERROR][0]
        assert values(err)['link state'] == 'disconnected'
        assert int(values(err)['serial errors']) >= 1
        n_before_plug = len(stamps)
        t_plug = rclpy.clock.Clock().now().nanoseconds
        n = seen.count(name)
        board.stdin.write('plug\n')
        board.stdin.flush()
        assert dom.spin_until(
            lambda: seen.is_(name, Level.OK, 'running (connection', n), HANG_S
        ), log_text()
        assert dom.spin_until(lambda: len(stamps) > n_before_plug + 50, HANG_S), log_text()
        assert Level.ERROR in seen.levels(name)
        assert seen.levels(name)[-1] == Level.OK
        last = values(seen.last(name))
        assert int(last['connections']) > connections
        assert last['timeline connection'] == last['connections']
        assert last['link state'] == 'running'
        # the stamps: ROS time, on the sample grid, only forward; the second connection starts
        # after the replug (sample clock restarted at the enable, not at 0)
        grid, period = SampleGrid(BRIDGE_FS), int(1e9 / BRIDGE_FS)
        assert all(s >= ROS_TIME_FROM_NS for s in stamps)
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert all(grid.ns(sample_index(s, BRIDGE_FS)) == s for s in stamps)
        assert stamps[0] >= t_start - period  # the first connection enabled after the start
        second = stamps[n_before_plug:]
        assert second and second[0] >= t_plug - period
        assert stamps[n_before_plug - 1] < t_plug
        print_transitions(
            seen, name, ('link state', 'connections', 'serial errors', 'line rate [lines/s]')
        )
    finally:
        if bridge is not None and bridge.poll() is None:
            bridge.send_signal(2)
            try:
                bridge.wait(60)
            except Exception:
                bridge.kill()
        if board.poll() is None:
            board.kill()
        board.wait(10)
        dom.close()


# ---- levels of each provider, one by one ------------------------------------------------------


def test_plant_status_is_stale_before_the_loop_then_error_on_a_trip():
    dom = Domain({'overcurrent_trip_multiple': 1.0}, extra=PERIOD)  # trips above 7 A
    try:
        plant = dom.add(PlantNode(context=dom.context))
        s = plant.diagnostics.publish()
        assert level_of(s) == Level.STALE and s.message == 'waiting for observer and controller'
        assert s.name == 'plant: drive' and s.hardware_id == 'simulated_pmsm'
        pl = plant.plant
        pl.enabled = True  # as at the first command (the drive starts disabled, coasting)
        for k in range(4000):  # the full voltage into a motor at 500 rpm: the current trips it
            pl.advance(100.0, k / FS)
            if pl.tripped:
                break
        assert pl.tripped
        s = plant.diagnostics.publish()
        assert level_of(s) == Level.ERROR and s.message.startswith('over-current trip at t = ')
        v = values(s)
        assert v['over-current trip'] == 'true' and float(v['trip i_q [A]']) > 7.0
        assert int(v['voltage clipped samples']) == k + 1  # 100 V clipped to V_dc / sqrt(3)
        # the clipping of the period shows too, after the trip
        assert 'u_q clipped to the drive limit' in s.message
    finally:
        dom.close()


def test_bridge_status_is_error_when_the_port_cannot_be_opened(tmp_path):
    from nt_event_control.nodes.bridge_node import BridgeNode

    port = str(tmp_path / 'no_such_board')
    dom = Domain({}, extra=['--params-file', SIMPLEFOC_YAML, '-p', f'bridge:port:={port}'])
    try:
        bridge = dom.add(BridgeNode(context=dom.context))
        s = bridge.diagnostics.publish()  # unconfigured: the port is not opened yet
        assert (level_of(s), s.message) == (Level.STALE, 'unconfigured: port closed')
        assert bridge.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert bridge.link.open_failures == 1
        s = bridge.diagnostics.publish()
        assert level_of(s) == Level.ERROR and 'configure failed: cannot open' in s.message
        assert s.hardware_id == port and values(s)['link state'] == 'closed'
        assert values(s)['lifecycle state'] == 'unconfigured'
        assert s.name == 'bridge: serial link'
    finally:
        dom.close()


@pytest.mark.parametrize('value', ['0.0', '61.0', 'fast'])
def test_every_node_refuses_a_bad_diagnostics_period(value):
    dom = Domain({}, extra=['-p', f'diagnostics_period_s:={value}'])
    try:
        for cls in (PlantNode, ObserverNode, ControllerNode):
            with pytest.raises(StartupError, match="parameter 'diagnostics_period_s'"):
                cls(context=dom.context)
    finally:
        dom.close()


def test_diagnostics_period_is_no_unknown_override():
    dom = Domain({}, extra=PERIOD)
    try:
        for cls in (PlantNode, ObserverNode, ControllerNode):
            node = dom.add(cls(context=dom.context))
            assert 'diagnostics_period_s' not in unused_overrides(node)
            assert node.diagnostics.period_s == 0.2
    finally:
        dom.close()


def test_controller_status_warns_while_the_estimates_are_stale():
    dom = Domain({}, extra=PERIOD)
    try:
        controller = dom.add(ControllerNode(context=dom.context))
        s = controller.diagnostics.publish()
        assert level_of(s) == Level.STALE
        controller.pairing.first_k, controller.pairing.last_k = 0, 99  # as after 100 samples
        s = controller.diagnostics.publish()
        assert (level_of(s), s.message) == (Level.OK, 'tracking')
        assert values(s)['samples in this timeline'] == '100'
        controller.estimates_stale, controller.stale_samples = True, 30
        s = controller.diagnostics.publish()
        assert level_of(s) == Level.WARN
        assert s.message == 'disturbance estimates stale: policy hold_command'  # the default
        assert values(s)['stale-estimate samples'] == '30'
        controller.estimates_stale = False  # back; the 30 samples were in the last period
        controller.pairing.last_k = 199
        s = controller.diagnostics.publish()
        assert level_of(s) == Level.OK  # no stale sample since the previous report
    finally:
        dom.close()


def test_bridge_status_is_error_on_a_latched_drive_fault(tmp_path):
    from nt_event_control.nodes.bridge_node import BridgeNode
    from nt_event_control.simplefoc import link as L

    port = str(tmp_path / 'no_such_board')
    dom = Domain({}, extra=['--params-file', SIMPLEFOC_YAML, '-p', f'bridge:port:={port}'])
    try:
        bridge = dom.add(BridgeNode(context=dom.context))
        link = bridge.link
        with link._lock:  # as _drive_fault_locked leaves it
            link.state, link.fault_reason = L.FAULT, 'the drive is not following its voltage'
            link.drive_faults = 1
        s = bridge.diagnostics.publish()
        assert level_of(s) == Level.ERROR
        assert s.message == (
            'drive fault latched: the drive is not following its voltage; restart the bridge'
        )
        assert values(s)['drive faults'] == '1' and values(s)['link state'] == 'fault'
    finally:
        dom.close()
