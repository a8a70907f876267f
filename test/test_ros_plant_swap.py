# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
A stand-in plant replaces the project's plant node, and the loop still closes.

The stand-in plant is written here from the README's topic contract alone (no project code for
the plant side).  This is the proof that a hardware bridge can take the plant's place.
"""

import math
import time

from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.runner import make_executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from ros_helpers import RosContext
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray


# README contract: reliable, volatile, keep-last 1000 on every topic of the loop.
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
FS = 20000.0
REOFFER_S = 0.1  # README, lockstep handshake: an undecided sample is offered again this often


class StandInMotor(Node):
    """
    A PMSM with 10 % more inertia and 5 % more resistance than the controller's model.

    It is integrated by forward Euler with 20 substeps; speaks joint_states / u_q_command /
    lockstep/decided as the README says, start-up handshake included: sample 0 once two
    subscribers match joint_states, and an undecided sample published again, unchanged, every
    0.1 s.
    """

    def __init__(self, context, n_samples, speed0_rad_s):
        super().__init__('standin_motor', context=context)
        self.np_, self.psi, self.ls = 4.0, 0.0064, 2.0e-4
        self.rs, self.j, self.b = 0.36 * 1.05, 7.066e-6 * 1.1, 2.637e-6
        self.w = speed0_rad_s
        self.iq = self.b * self.w / (self.np_ * self.psi)
        self.theta = 0.0
        self.u = 0.0
        self.u_applied = 0.0
        self.k = 0
        self.n = n_samples
        self.received = 0
        self.decided = (-1, 0)
        self.speeds = []
        self.started = False
        self.finished = False
        self.pub = self.create_publisher(JointState, 'joint_states', QOS)
        self.create_subscription(Float64MultiArray, 'u_q_command', self._on_cmd, QOS)
        self.create_subscription(UInt64MultiArray, 'lockstep/decided', self._on_decided, QOS)
        self.reoffers = 0
        self._offered = None  # the sample published at the previous re-offer tick
        self._msg = None
        self.create_timer(0.01, self._start)
        self.create_timer(REOFFER_S, self._reoffer)

    def _start(self):
        if (
            not self.started
            and self.pub.get_subscription_count() >= 2
            and self.count_publishers('lockstep/decided')
        ):
            self.started = True
            self._publish()

    def _publish(self):
        msg = JointState()
        ns = int(round(self.k * 1e9 / FS))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.name = ['motor', 'motor_u_q']
        msg.position = [self.theta, math.nan]
        msg.velocity = [self.w, math.nan]
        msg.effort = [self.iq, self.u_applied]
        self.speeds.append(self.w)
        self._msg = msg
        self.pub.publish(msg)

    def _reoffer(self):
        if self.started and not self.finished and self._offered == self.k:
            self.reoffers += 1
            self.pub.publish(self._msg)  # the same stamp and values
        self._offered = self.k

    def _on_cmd(self, msg):
        self.received += 1
        self.u = max(-24 / math.sqrt(3), min(24 / math.sqrt(3), msg.data[0]))
        self._maybe_step()

    def _on_decided(self, msg):
        self.decided = (int(msg.data[0]), int(msg.data[1]))
        self._maybe_step()

    def _maybe_step(self):
        while not self.finished and self.decided[0] == self.k and self.received >= self.decided[1]:
            if self.k + 1 >= self.n:
                self.finished = True
                return
            h = 1.0 / FS / 20
            tl = 0.2 if self.k / FS >= 0.2 else 0.0
            for _ in range(20):
                dw = (self.np_ * self.psi * self.iq - self.b * self.w - tl) / self.j
                di = (-self.rs * self.iq - self.np_ * self.psi * self.w + self.u) / self.ls
                self.w += h * dw
                self.iq += h * di
                self.theta += h * self.w
            self.u_applied = self.u
            self.k += 1
            self._publish()


def test_loop_closes_with_a_stand_in_plant():
    overrides = {
        'reference_times_s': [0.0, 0.05],
        'reference_speed_rpm': [500.0, 1000.0],
        'm': 0.2,
    }
    with RosContext(overrides) as ctx:
        observer = ObserverNode(context=ctx)
        controller = ControllerNode(context=ctx)
        motor = StandInMotor(ctx, n_samples=8001, speed0_rad_s=500 * math.pi / 30)
        ex = make_executor(context=ctx)
        for n in (observer, controller, motor):
            ex.add_node(n)
        end = time.monotonic() + 240
        while not motor.finished and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.5)
        ex.shutdown()
        assert motor.finished, f'loop stalled at sample {motor.k}'
        rpm = [w * 30 / math.pi for w in motor.speeds]
        print(
            'rpm at 0.2 s, end, max after 60 ms, triggers:',
            rpm[3999],
            rpm[-1],
            max(rpm[1200:]),
            motor.received,
        )
        # tracked the step to 1000 rpm and rejected the 0.2 N m load applied at 0.2 s
        assert abs(rpm[3999] - 1000.0) < 40.0  # t = 0.2 s, before the load
        assert abs(rpm[-1] - 1000.0) < 40.0  # t = 0.4 s, after the load
        assert max(rpm[1200:]) < 1150.0  # no runaway
        assert controller.trigger_count == motor.received > 10
        for n in (observer, controller, motor):
            n.destroy_node()
