# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Hardware bridge node: a SimpleFOC motor board over a serial port, in place of the simulated plant.

It speaks the same topics as :mod:`.plant_node`, so ``observer`` and ``controller`` run
unchanged (README, "Topic contract" and "SimpleFOC hardware bridge"):

* each monitoring line of the board becomes one ``joint_states`` message
  ``[J, J + "_u_q"]``: angle [rad], speed [rad/s], i_q [A] (the board prints mA), and the
  applied u_q [V] (the board's voltage.q if monitored, else the last target sent).  The
  stamp is the line's sample instant on the bridge's timeline (see :mod:`..simplefoc.link`),
  which restarts at 0 with each connection, so observer and controller start afresh
  (their clock-reset rule) and the reference schedule runs from the enable;
* each ``u_q_command`` message is written at once as one target line, and only then:
  bytes on the wire scale with the triggers.  Nothing is written while the port is
  not connected and configured; such commands are dropped and counted.

Faults: controller liveliness lost (lease ``command_lease_s``) -> zero target and motor
disabled until the next command; serial error or port gone -> best-effort zero target and
disable, reconnect with back-off; shutdown (SIGINT/SIGTERM) -> zero target, disable,
close.  The serial work is :class:`..simplefoc.link.CommanderLink` (no ROS), run in a
reader thread of this node.
"""

from __future__ import annotations

import math
import threading

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .contract import COMMAND_LEASE_OFFERED_S
from .contract import CommandLiveliness
from .contract import ns_to_stamp
from .contract import qos_command_subscription
from .contract import QOS_MEASUREMENT
from .contract import sample_ns
from .contract import TOPIC_COMMAND
from .contract import TOPIC_MEASUREMENT
from .parameters import declare_core_parameters
from .parameters import StartupError
from .runner import run_node
from ..core.errors import ParameterError
from ..core.params import BRIDGE
from ..core.params import BRIDGE_SPECS
from ..core.params import specs_for
from ..core.reference import rpm_to_rad_s
from ..simplefoc.config import commander_config
from ..simplefoc.link import CommanderLink
from ..simplefoc.protocol import bits_per_second


LINK_CAPACITY_SHARE = 0.9  # the monitoring stream may use at most this share of the baud rate


class BridgeNode(Node):
    """The SimpleFOC board behind the topic contract."""

    def __init__(self, **kwargs):
        super().__init__('bridge', **kwargs)
        lease_spec = specs_for('pmsm')['command_lease_s']
        self.params = p = declare_core_parameters(
            self, BRIDGE, extra=list(BRIDGE_SPECS.values()) + [lease_spec]
        )
        try:
            self.cfg = cfg = commander_config(p)
            self.link = CommanderLink(
                cfg,
                p['port'],
                p['baud_rate'],
                p['sample_rate_hz'],
                on_sample=self._on_sample,
                on_event=self._on_link_event,
                reply_timeout_s=p['reply_timeout_s'],
                boot_timeout_s=p['boot_timeout_s'],
                backoff_initial_s=p['reconnect_backoff_initial_s'],
                backoff_max_s=p['reconnect_backoff_max_s'],
                rate_check_s=p['rate_check_s'],
                rate_tolerance=p['rate_tolerance'],
                ready=self._loop_ready,
            )
        except ParameterError as err:
            raise StartupError(str(err)) from None
        lease = p['command_lease_s']
        if not (math.isfinite(lease) and lease >= COMMAND_LEASE_OFFERED_S):
            raise StartupError(
                f"parameter 'command_lease_s': must be >= {COMMAND_LEASE_OFFERED_S} s, "
                f'the liveliness lease the controller offers on {TOPIC_COMMAND}, got {lease}'
            )
        self.monitor_bits_per_s = self._monitor_bits_per_second()
        if (
            p['link_capacity_check']
            and self.monitor_bits_per_s > LINK_CAPACITY_SHARE * p['baud_rate']
        ):
            raise StartupError(
                f"parameter 'baud_rate': {p['baud_rate']} bit/s cannot carry the monitoring "
                f'stream ({len(cfg.monitor_variables)} variables at sample_rate_hz '
                f'{p["sample_rate_hz"]:g} Hz needs about {self.monitor_bits_per_s:.0f} bit/s, '
                f'limit {LINK_CAPACITY_SHARE:.0%} of the baud rate): raise baud_rate, monitor '
                f'fewer variables or lower sample_rate_hz (link_capacity_check: false for a '
                f'native-USB board, whose baud rate is nominal)'
            )
        if p['wait_for_subscribers'] < 0:
            raise StartupError(
                f"parameter 'wait_for_subscribers': must be >= 0, got {p['wait_for_subscribers']}"
            )
        self.fs = p['sample_rate_hz']
        self.pub_meas = self.create_publisher(JointState, TOPIC_MEASUREMENT, QOS_MEASUREMENT)
        self.liveliness = CommandLiveliness(
            self, self._on_controller_lost, 'the next command re-enables the motor'
        )
        self.sub_cmd = self.create_subscription(
            Float64MultiArray,
            TOPIC_COMMAND,
            self._on_command,
            qos_command_subscription(lease),
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=self.liveliness, incompatible_qos=self._on_command_incompatible
            ),
        )
        joint = p['joint_name']
        self._msg = JointState()
        self._msg.name = [joint, joint + '_u_q']
        self.commands_received = 0
        self.commands_rejected = 0
        self._stop = threading.Event()
        self._reader = threading.Thread(
            target=self.link.run, args=(self._stop,), name='simplefoc-link', daemon=True
        )
        self.get_logger().info(
            f'SimpleFOC bridge on {p["port"]} at {p["baud_rate"]} baud, '
            f"motor '{cfg.motor_letter}', monitoring "
            f'{",".join(cfg.monitor_variables)} (MMS{cfg.monitor_flags}, '
            f'downsample {cfg.monitor_downsample}) '
            f'~{self.monitor_bits_per_s:.0f} bit/s at {self.fs:g} Hz'
        )
        self._reader.start()

    def _loop_ready(self) -> bool:
        """
        Return whether observer and controller are matched.

        Called from the link's thread before it enables.
        """
        return (
            self.pub_meas.get_subscription_count() >= self.params['wait_for_subscribers']
            and self.sub_cmd.get_publisher_count() >= 1
        )

    def _monitor_bits_per_second(self) -> float:
        """
        Return the monitoring stream's line rate with values of a plausible size.

        The values are: rated speed and current, the voltage limit, an angle of four digits.
        """
        p, cfg = self.params, self.cfg
        typical = {
            'target': -p['bus_voltage_v'],
            'voltage_q': -p['bus_voltage_v'],
            'voltage_d': -1.0,
            'current_q': -1000.0 * p['rated_current_a'],
            'current_d': -1000.0,
            'velocity': -rpm_to_rad_s(p['rated_speed_rpm']),
            'angle': 1000.0,
        }
        return bits_per_second(len(cfg.monitor_line(typical)) * p['sample_rate_hz'])

    # ---- board -> ROS (reader thread) ------------------------------------------------------
    def _on_sample(self, k: int, sample, arrival_ns: int) -> None:
        msg = self._msg
        ns_to_stamp(sample_ns(k, self.fs), msg.header.stamp)
        u_q = sample.voltage_q_v if sample.voltage_q_v is not None else self.link.last_sent_u
        msg.position = [sample.angle_rad if sample.angle_rad is not None else math.nan, math.nan]
        msg.velocity = [sample.velocity_rad_s, math.nan]
        msg.effort = [sample.current_q_a, u_q]
        self.pub_meas.publish(msg)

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
        if len(msg.data) != 1 or not math.isfinite(msg.data[0]):
            self.commands_rejected += 1
            self.get_logger().warning(
                f'ignoring malformed u_q_command {list(msg.data)!r}', throttle_duration_sec=1.0
            )
            return
        if not self.link.send_target(float(msg.data[0])):
            self.get_logger().warning(
                f'u_q_command dropped: the board is {self.link.state} (nothing is sent until '
                f'it is connected and configured)',
                throttle_duration_sec=1.0,
            )

    def _on_controller_lost(self) -> None:
        self.link.safe_stop(
            f'controller lost: no live {TOPIC_COMMAND} publisher (lease '
            f'{self.params["command_lease_s"]} s)'
        )

    def _on_command_incompatible(self, info) -> None:
        self.get_logger().error(
            f'a {TOPIC_COMMAND} publisher offers QoS incompatible with this bridge (policy '
            f'{getattr(info.last_policy_kind, "name", info.last_policy_kind)}); '
            f'its commands are not received',
            throttle_duration_sec=5.0,
        )

    # ---- end -------------------------------------------------------------------------------
    def summary(self) -> dict:
        out = {
            'commands_received': self.commands_received,
            'commands_rejected': self.commands_rejected,
            'controller_lost': self.liveliness.lost,
        }
        out.update(self.link.counters())
        return out

    def stop_link(self) -> bool:
        """
        Stop the reader thread; zero target, disable and close.

        True if the board acknowledged.
        """
        self._stop.set()
        self._reader.join(timeout=2.0)
        return self.link.shutdown()

    def on_exit(self) -> int:
        acked = self.stop_link()
        s = self.summary()
        s['disable_acknowledged'] = acked
        self.get_logger().info('bridge summary: ' + ', '.join(f'{k}={v}' for k, v in s.items()))
        return 0

    def destroy_node(self):
        if not self._stop.is_set():
            self.stop_link()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(BridgeNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
