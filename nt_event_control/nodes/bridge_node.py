# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Hardware bridge node: a SimpleFOC motor board over a serial port, in place of the simulated plant.

It speaks the same topics as :mod:`.plant_node`, so ``observer`` and ``controller`` run
unchanged (doc/ros_interface.md, "Topic contract" and "SimpleFOC hardware bridge"):

* each monitoring line of the board becomes one ``joint_states`` message
  ``[J, J + "_u_q"]``: angle [rad] (NaN unless monitored), speed [rad/s], i_q [A] (the board
  prints mA), and the applied u_q [V]: the board's voltage.q (else its last target echo) while
  the board is enabled, 0 while it is disabled (the firmware keeps printing a stale voltage.q).
  The stamp is the line's sample instant on the node's clock (ROS time): t_enable + j / fs for
  the j-th line of a connection, t_enable on the sample grid and after the previous connection's
  last stamp, so stamps only go forward, across reconnects too (:class:`.timeline.BridgeTimeline`);
  a reconnect is a gap in the stamps, not a restarted simulation, and the controller's reference
  schedule runs from its first sample (:class:`.timeline.ScheduleClock`);
* each ``u_q_command`` message is written at once as one target line, and only then:
  bytes on the wire scale with the triggers.  Nothing is written while the port is
  not connected and configured; such commands are dropped and counted;
* ``lockstep/decided`` is read to measure each sample's decision latency (:mod:`.latency`):
  line arrival -> receipt of the controller's decision on that sample (its command, when it
  fires, is published and written before), p50 / p99 / max and the samples never decided, in
  the summary and on /diagnostics.  That is one more callback per sample (measured at
  2 kHz: about 10-12 % of a core on a loaded 2-core host); ``decision_latency: false`` (read at
  start) does without the subscription and the figures.

Faults: controller liveliness lost (lease ``command_lease_s``) -> zero target and motor
disabled until the next command; serial error or port gone -> best-effort zero target and
disable, reconnect with back-off; board reset -> zero target, disable, configure again; drive
not following, or the board's watchdog disabled the motor (this process stood still, or the
cable was pulled; doc/board_watchdog.md) -> zero target, disable, latched fault.  The link's
thread writes the watchdog's keep-alive (``watchdog_keepalive_s``); a board without a watchdog
is refused at configure (``require_board_watchdog``).  The serial work is
:class:`..simplefoc.link.CommanderLink` (no ROS), run in a reader thread of this node.

Managed node (``rclpy.lifecycle``; doc/simplefoc_hardware.md).  The motor is enabled
only while the node is **active**:

* ``configure``: open the port, configure and verify the board (the link's ``configured``
  state: motor disabled, ``ME0``); a port that cannot be opened, or a board that does not
  answer as configured in ``configure_attempts`` (3) attempts in a row, is FAILURE, the port
  closed again, with an error line naming the cause;
* ``activate``: from then on the link sends ``ME1`` once the observer and controller are
  there (at once if they are) and samples are published; refused (FAILURE) when the port is
  not open any more (unplugged since configure) or a drive fault is latched;
* ``deactivate``: zero target and ``ME0`` at once, no more samples, commands dropped (counted);
* ``cleanup``: zero target, ``ME0``, port closed; ``shutdown`` (from any state) and
  ``on_error`` the same.  Shutdown ends the process (``finished``).

``autostart`` (default false) takes the node through configure and activate when it starts.
Transitions that are impossible from the current state are refused (:mod:`.lifecycle`).

Shutdown runs the safe stop (zero target, ``ME0``, wait for its echo, close) exactly once on
every exit path -- SIGINT/SIGTERM (first or repeated), an exception, ``destroy_node``, the
interpreter exiting: the reader thread does it as its last act, so a signal in the main thread
cannot cut it short; :meth:`BridgeNode.stop_link` waits for it.  SIGINT and SIGTERM never raise
in this node: its own handlers set ``finished`` (the runner's loop ends, then ``on_exit``) and
count; once the summary is logged they are ignored (Python resets its handlers to terminate when
the interpreter finalizes).
"""

from __future__ import annotations

import math
import signal
import threading
import time

from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import ParameterType
from rclpy.lifecycle import LifecycleNode
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray

from . import lifecycle
from .contract import COMMAND_LEASE_OFFERED_S
from .contract import CommandLiveliness
from .contract import qos_command_subscription
from .contract import QOS_DECIDED
from .contract import QOS_MEASUREMENT
from .contract import TOPIC_COMMAND
from .contract import TOPIC_DECIDED
from .contract import TOPIC_MEASUREMENT
from .diagnostics import declare_period
from .health import bridge_diagnostics
from .latency import DecisionLatency
from .lifecycle import FAILURE
from .lifecycle import SUCCESS
from .parameters import declare_core_parameters
from .parameters import declare_node_parameter
from .parameters import StartupError
from .realtime import declare_realtime
from .runner import run_node
from .timeline import BridgeTimeline
from .wire import command_layout
from .wire import decided_layout
from .wire import measurement_layout
from .wire import raw_callback
from .writers import declare_writer_parameter
from .writers import OneWriter
from ..core.errors import ParameterError
from ..core.params import BRIDGE
from ..core.params import BRIDGE_SPECS
from ..core.params import specs_for
from ..simplefoc import link as L
from ..simplefoc.config import commander_config
from ..simplefoc.config import make_link
from ..simplefoc.protocol import bits_per_second


LINK_CAPACITY_SHARE = 0.9  # the monitoring stream may use at most this share of the baud rate


class BridgeNode(LifecycleNode):
    """The SimpleFOC board behind the topic contract, as a managed node."""

    # what run_node reads when no --params-file is given (the hardware scenario, not the paper's)
    DEFAULT_PARAMS_FILE = 'simplefoc.yaml'

    def __init__(self, **kwargs):
        super().__init__('bridge', **kwargs)
        lease_spec = specs_for('pmsm')['command_lease_s']
        # before declare_core_parameters, whose unknown-override warning would name it
        self.diagnostics_period_s = declare_period(self)
        self.realtime = declare_realtime(self)  # applied by the runner (module realtime)
        autostart = lifecycle.declare_autostart(self, False)
        # configure fails at once when the port cannot be opened, else after this many failed
        # configurations of the board in a row (the line-rate check can fail on a busy host)
        self.configure_attempts = lifecycle.declare_configure_attempts(self, 3)
        measure = declare_node_parameter(
            self,
            ParameterDescriptor(
                name='decision_latency',
                type=ParameterType.PARAMETER_BOOL,
                description='read lockstep/decided to measure the decision latency of each sample '
                '(one callback per sample) (read at start)',
                read_only=True,
            ),
            True,
            'must be true or false',
        )
        follow = declare_writer_parameter(self, 'command_writer', TOPIC_COMMAND)
        self.params = p = declare_core_parameters(
            self, BRIDGE, extra=list(BRIDGE_SPECS.values()) + [lease_spec]
        )
        try:
            self.cfg = cfg = commander_config(p)
            self.link = make_link(
                p, on_sample=self._on_sample, on_event=self._on_link_event, ready=self._loop_ready
            )
        except ParameterError as err:
            raise StartupError(str(err)) from None
        lease = p['command_lease_s']
        if not (math.isfinite(lease) and lease >= COMMAND_LEASE_OFFERED_S):
            raise StartupError(
                f"parameter 'command_lease_s': must be >= {COMMAND_LEASE_OFFERED_S} s, "
                f'the liveliness lease the controller offers on {TOPIC_COMMAND}, got {lease}'
            )
        # worst case: every field at its plausibility limit, and a target echo every sample
        worst_bytes = cfg.worst_case_line_bytes() + cfg.worst_case_echo_bytes()
        self.monitor_bits_per_s = bits_per_second(worst_bytes * p['sample_rate_hz'])
        if (
            p['link_capacity_check']
            and self.monitor_bits_per_s > LINK_CAPACITY_SHARE * p['baud_rate']
        ):
            raise StartupError(
                f"parameter 'baud_rate': {p['baud_rate']} bit/s cannot carry the board's stream "
                f'in the worst case ({cfg.worst_case_line_bytes()}-byte lines of '
                f"{','.join(cfg.monitor_variables)} with {cfg.monitor_decimals} decimals and a "
                f'{cfg.worst_case_echo_bytes()}-byte target echo at sample_rate_hz '
                f"{p['sample_rate_hz']:g} Hz need {self.monitor_bits_per_s:.0f} bit/s, limit "
                f'{LINK_CAPACITY_SHARE:.0%} of the baud rate): raise baud_rate, monitor fewer '
                f'variables (angle is the widest) or decimals, or lower sample_rate_hz '
                f'(link_capacity_check: false for a native-USB board, whose baud rate is nominal)'
            )
        if p['wait_for_subscribers'] < 0:
            raise StartupError(
                f"parameter 'wait_for_subscribers': must be >= 0, got {p['wait_for_subscribers']}"
            )
        self.fs = p['sample_rate_hz']
        self.timeline = BridgeTimeline(self.fs)  # stamps on the node's clock (reader thread)
        self.pub_meas = self.create_publisher(JointState, TOPIC_MEASUREMENT, QOS_MEASUREMENT)
        self.liveliness = CommandLiveliness(
            self, self._on_controller_lost, 'the next command re-enables the motor'
        )
        self.active = False  # before the writer check below: its fault handler reads it
        # one writer per input (nodes/writers.py): a second one stops the motor
        qos_cmd = qos_command_subscription(lease)
        self.command_writer = OneWriter(
            self,
            TOPIC_COMMAND,
            qos_cmd,
            follow,
            on_fault=self._on_command_writer_fault,
            remember=True,
        )
        self.sub_cmd = self.command_writer.subscribe(
            Float64MultiArray,
            raw_callback(command_layout(), self._on_command, self.get_logger()),
            admit=True,
            liveliness=self._on_command_liveliness,
            incompatible_qos=self._on_command_incompatible,
        )
        self._layout = measurement_layout(p['joint_name'])  # joint_states as bytes (wire.py)
        # line arrival -> lockstep/decided receipt per sample, fixed memory (module latency)
        self.latency = DecisionLatency() if measure else None
        if measure:
            self.create_subscription(
                UInt64MultiArray,
                TOPIC_DECIDED,
                raw_callback(decided_layout(), self._on_decided, self.get_logger()),
                QOS_DECIDED,
                raw=True,
            )
        self.commands_received = 0
        self.commands_rejected = 0
        self.commands_inactive = 0  # arrived while the node was not active: dropped
        self.signals_during_stop = 0
        self.active = False  # the lifecycle state is active: the motor may be enabled
        self.configure_failure = None  # why the last configure failed (None: it did not)
        self._stop = threading.Event()
        self._stopped = None  # the board's acknowledgement of the last safe stop
        self._reader = None  # the link's thread, from configure to cleanup
        # Not a daemon: the interpreter waits for the reader's safe stop, whatever ends the main
        # thread; the atexit hook (run before non-daemon threads are joined) makes it stop.
        self._daemon = False
        register = getattr(threading, '_register_atexit', None)
        if register is None:  # pragma: no cover - Python < 3.9
            self._daemon = True
        else:
            register(self._on_interpreter_exit)
        self.get_logger().info(
            f"SimpleFOC bridge on {p['port']} at {p['baud_rate']} baud, "
            f"motor '{cfg.motor_letter}', monitoring "
            f"{','.join(cfg.monitor_variables)} (MMS{cfg.monitor_flags}, "
            f'downsample {cfg.monitor_downsample}) '
            f'<= {self.monitor_bits_per_s:.0f} bit/s at {self.fs:g} Hz'
        )
        self.diagnostics = bridge_diagnostics(self)
        # SIGINT/SIGTERM only ask the bridge to finish (run_node watches ``finished``) and are
        # counted; they never raise, so none can land inside a callback or cut the safe stop short
        self.finished = False
        self.signals_received = 0
        self._previous_handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous_handlers[sig] = signal.signal(sig, self._on_signal)
        lifecycle.guard_transitions(self)
        if autostart:
            lifecycle.start(self)

    # ---- lifecycle (the executor's thread, or the constructor for autostart) --------------
    def on_configure(self, state) -> lifecycle.TransitionCallbackReturn:
        """Open the port and configure the board, motor disabled; FAILURE says why."""
        link = self.link
        self.configure_failure = None
        link.reopen()
        opens, failures = link.open_failures, link.connect_failures + link.serial_errors
        self._stop = threading.Event()
        self._stopped = None
        self._reader = threading.Thread(
            target=link.run, args=(self._stop,), name='simplefoc-link', daemon=self._daemon
        )
        self._reader.start()
        cause = None
        while cause is None:  # bounded: each attempt ends within boot_timeout_s + the replies
            if link.state in (L.CONFIGURED, L.RUNNING, L.FAULT):
                break
            if link.open_failures > opens or (
                link.connect_failures + link.serial_errors >= failures + self.configure_attempts
            ):
                cause = link.last_failure or 'serial error during configuration'
            elif self.finished:
                cause = 'stop requested'
            elif not self._reader.is_alive():
                cause = 'the link thread ended'
            else:
                self._stop.wait(0.01)
        if cause is not None:
            self.stop_link()
            self.configure_failure = cause
            self.get_logger().error(
                f"configure failed on {self.params['port']}: {cause}; port closed, motor "
                f'disabled (state unconfigured)'
            )
            return FAILURE
        self.get_logger().info(
            f"configured: board on {self.params['port']} configured and verified, motor "
            f'disabled (ME0); activate to enable it'
        )
        return SUCCESS

    def on_activate(self, state) -> lifecycle.TransitionCallbackReturn:
        """Let the link enable the motor (once observer and controller are there)."""
        link = self.link
        # configuring: configured by this node's configure, now verified again (it reset, or a
        # poll went unanswered); the motor is enabled only once that succeeds
        if link.fault_reason is not None or link.state not in (
            L.CONFIGURED,
            L.RUNNING,
            L.CONFIGURING,
        ):
            why = {
                L.DISCONNECTED: 'the port is not open (unplugged? ' + str(link.last_failure) + ')',
                L.FAULT: f'a drive fault is latched ({link.fault_reason}); cleanup, configure',
                L.CLOSED: 'the port is closed',
            }.get(link.state, link.state)
            if link.fault_reason is not None:  # latched, also while it is configured again
                why = f'a drive fault is latched ({link.fault_reason}); cleanup, configure'
            self.get_logger().error(
                f'activate refused: the board is not configured: {why}; motor not enabled'
            )
            return FAILURE
        self.active = True
        if link.watchdog_checked and link.board_watchdog_ms is None:
            self.get_logger().warning(
                'the board has no command watchdog (require_board_watchdog: false): if this '
                'host stops (frozen, killed, cable pulled) the motor keeps its last target'
            )
        wait = '' if self._loop_ready() else ' once the observer and controller are there'
        self.get_logger().info(f'active: the motor is enabled (ME1){wait}; samples published')
        return SUCCESS

    def on_deactivate(self, state) -> lifecycle.TransitionCallbackReturn:
        """Zero target and ME0 now; no samples, commands dropped."""
        self.active = False  # first: the link's ready() says no from here on
        self.link.disarm()
        self.get_logger().info(
            'inactive: zero target and ME0 sent; no samples published, commands dropped'
        )
        return SUCCESS

    def on_cleanup(self, state) -> lifecycle.TransitionCallbackReturn:
        """Zero target, ME0, close the port."""
        self.active = False
        acked = self.stop_link()
        self.get_logger().info(f'cleaned up: port closed (ME0 acknowledged: {acked})')
        return SUCCESS

    def on_shutdown(self, state) -> lifecycle.TransitionCallbackReturn:
        """From any state: zero target, ME0, close; then the process ends."""
        self.active = False
        acked = self.stop_link()
        self.get_logger().info(
            f'shut down from {state.label}: motor disabled (ME0 acknowledged: '
            f'{acked}), port closed'
        )
        self.finished = True
        return SUCCESS

    def on_error(self, state) -> lifecycle.TransitionCallbackReturn:
        """Handle a transition that raised: zero target, ME0, close; back to unconfigured."""
        self.active = False
        self.stop_link()
        self.get_logger().error(
            f'error in a transition from {state.label}: motor disabled, '
            f'port closed (state unconfigured)'
        )
        return SUCCESS

    def _on_interpreter_exit(self) -> None:
        self._stop.set()

    def _on_signal(self, signum, frame) -> None:
        self.signals_received += 1
        self.finished = True

    def _loop_ready(self) -> bool:
        """
        Return whether the node is active and observer and controller are matched.

        Called from the link's thread before it enables the motor.
        """
        return (
            self.active
            and self.pub_meas.get_subscription_count() >= self.params['wait_for_subscribers']
            and self.sub_cmd.get_publisher_count() >= 1
        )

    # ---- board -> ROS (reader thread) ------------------------------------------------------
    def _on_sample(self, k: int, sample, arrival_ns: int, u_q: float) -> None:
        if not self.active:
            return
        timeline = self.timeline
        sec, nanosec = divmod(timeline.stamp_ns(k, arrival_ns, self._clock_now_ns), 1_000_000_000)
        angle = sample.angle_rad if sample.angle_rad is not None else math.nan
        speed, i_q = sample.velocity_rad_s, sample.current_q_a
        if self.latency is not None:  # before publishing: the decision may arrive meanwhile
            self.latency.offer(timeline.last_k, arrival_ns)  # the sample index of the stamp
        self.pub_meas.publish(
            self._layout.pack(sec, nanosec, angle, math.nan, speed, math.nan, i_q, u_q)
        )

    def _clock_now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_link_event(self, level: str, text: str) -> None:
        # one call site per severity: rclpy's logger refuses a severity change at the same site
        log = self.get_logger()
        if level == 'error':
            log.error(text)
        elif level == 'warning':
            log.warning(text, throttle_duration_sec=1.0)
        elif level == 'info':
            log.info(text)
        else:
            log.debug(text)

    # ---- ROS -> board ----------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        self.commands_received += 1
        if not self.active:
            self.commands_inactive += 1
            self.get_logger().warning(
                f'u_q_command dropped: the bridge is {lifecycle.state_label(self)}, not active '
                f'(ros2 lifecycle set {self.get_fully_qualified_name()} activate)',
                throttle_duration_sec=5.0,
            )
            return
        if len(msg.data) != 1 or not math.isfinite(msg.data[0]):
            self.commands_rejected += 1
            self.get_logger().warning(
                f'ignoring malformed u_q_command {list(msg.data)!r}', throttle_duration_sec=1.0
            )
            return
        if not self.link.send_target(float(msg.data[0])):
            why = (
                f'a latched drive fault ({self.link.fault_reason}); restart the bridge'
                if self.link.fault_reason
                else 'nothing is sent until it is connected and configured'
            )
            self.get_logger().warning(
                f'u_q_command dropped: the board is {self.link.state} ({why})',
                throttle_duration_sec=1.0,
            )

    def _on_decided(self, msg: UInt64MultiArray) -> None:
        if len(msg.data) == 2:
            self.latency.decide(int(msg.data[0]), time.monotonic_ns())

    def _on_controller_lost(self) -> None:
        if not self.active:
            return  # the motor is disabled already
        self.link.safe_stop(
            f'controller lost: no live {TOPIC_COMMAND} publisher (lease '
            f"{self.params['command_lease_s']} s)"
        )

    def _on_command_liveliness(self, info) -> None:
        self.command_writer.liveliness(info)  # first: which writer is followed
        self.liveliness(info)

    def _on_command_writer_fault(self, text: str) -> None:
        if self.active:
            self.link.safe_stop(f'{TOPIC_COMMAND}: one writer per input broken: {text}')

    def _on_command_incompatible(self, info) -> None:
        self.get_logger().error(
            f'a {TOPIC_COMMAND} publisher offers QoS incompatible with this bridge (policy '
            f"{getattr(info.last_policy_kind, 'name', info.last_policy_kind)}); "
            f'its commands are not received',
            throttle_duration_sec=5.0,
        )

    # ---- end -------------------------------------------------------------------------------
    def summary(self) -> dict:
        out = {
            'commands_received': self.commands_received,
            'commands_rejected': self.commands_rejected,
            **self.command_writer.counters('commands'),
            'commands_inactive': self.commands_inactive,
            'controller_lost': self.liveliness.lost,
        }
        out.update(self.link.counters())
        if self.latency is not None:
            out.update(self.latency.summary())
        return out

    def stop_link(self) -> bool:
        """
        Stop the reader thread, which then writes zero target and ME0 and closes; wait for it.

        Idempotent.  A KeyboardInterrupt (a repeated SIGINT/SIGTERM) during the wait is counted,
        not raised: the safe stop is never cut short.  True if the board acknowledged ME0 (the
        last time the port was open; None if it never was).
        """
        self.active = False
        if self._reader is None:
            return self._stopped
        self._stop.set()
        deadline = time.monotonic() + 3.0 * self.params['reply_timeout_s'] + 2.0
        while True:
            try:
                while self._reader.is_alive() and time.monotonic() < deadline:
                    self._reader.join(0.05)
                acked = self.link.shutdown(timeout_s=max(0.0, deadline - time.monotonic()))
                break
            except KeyboardInterrupt:
                self.signals_during_stop += 1
        self._stopped = acked
        self._reader = None
        return acked

    def _count_signal(self, signum, frame) -> None:
        self.signals_during_stop += 1

    def on_exit(self) -> int:
        # from here on SIGINT/SIGTERM only count: the safe stop and the summary must complete
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                signal.signal(sig, self._count_signal)
            except ValueError:  # not the main thread
                pass
        state = lifecycle.state_label(self)
        lifecycle.shut_down(self)  # on_shutdown: the safe stop, from any state
        acked = self.stop_link()
        s = self.summary()
        s['lifecycle_state'] = state
        s['disable_acknowledged'] = acked
        s['signals_received'] = self.signals_received
        s['signals_during_stop'] = self.signals_during_stop
        self.get_logger().info('bridge summary: ' + ', '.join(f'{k}={v}' for k, v in s.items()))
        # the rest is teardown; Python resets its own handlers to the default (terminate) when
        # the interpreter finalizes, so a late signal would still kill the exit: ignore them
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                signal.signal(sig, signal.SIG_IGN)
            except ValueError:  # not the main thread
                pass
        return 0

    def destroy_node(self):
        self.stop_link()
        for sig, handler in self._previous_handlers.items():  # in-process users get theirs back
            if signal.getsignal(sig) == self._on_signal:
                signal.signal(sig, handler)
        self._previous_handlers = {}
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(BridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
