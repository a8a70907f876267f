# SPDX-FileCopyrightText: 2026 nt_event_control maintainers
# SPDX-License-Identifier: Apache-2.0

"""
Bad measurements and estimates never produce an actuation.

The nodes count them by cause, and resume cleanly when good data returns.
"""

import math
import time

from nt_event_control.nodes.contract import QOS_COMMAND
from nt_event_control.nodes.contract import QOS_DECIDED
from nt_event_control.nodes.contract import QOS_ESTIMATES
from nt_event_control.nodes.contract import QOS_MEASUREMENT
from nt_event_control.nodes.contract import sample_ns
from nt_event_control.nodes.controller_node import ControllerNode
from nt_event_control.nodes.observer_node import ObserverNode
from nt_event_control.nodes.runner import make_executor
import pytest
import rclpy
from ros_helpers import RosContext
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import UInt64MultiArray


FS = 20000.0
W0 = 500 * math.pi / 30  # rad/s, the file's initial reference


class Rig:
    """
    Controller (and optionally observer) with a test node.

    The test node plays the plant and the observer.
    """

    def __init__(self, ctx, with_observer=False):
        self.ctrl = ControllerNode(context=ctx)
        self.obs = ObserverNode(context=ctx) if with_observer else None
        self.io = rclpy.create_node('rig', context=ctx)
        self.pub_meas = self.io.create_publisher(JointState, 'joint_states', QOS_MEASUREMENT)
        self.pub_est = self.io.create_publisher(JointState, 'disturbance_estimates', QOS_ESTIMATES)
        self.commands, self.decided, self.estimates = [], [], []
        self.io.create_subscription(
            Float64MultiArray,
            'u_q_command',
            lambda m: self.commands.append(m.data[0]),
            QOS_COMMAND,
        )
        self.io.create_subscription(
            UInt64MultiArray,
            'lockstep/decided',
            lambda m: self.decided.append(list(m.data)),
            QOS_DECIDED,
        )
        if with_observer:
            self.io.create_subscription(
                JointState,
                'disturbance_estimates',
                lambda m: self.estimates.append(m),
                QOS_ESTIMATES,
            )
        self.ex = make_executor(context=ctx)
        for n in (self.ctrl, self.obs, self.io):
            if n is not None:
                self.ex.add_node(n)
        subs = 2 if with_observer else 1
        assert self.spin_until(
            lambda: (
                self.pub_meas.get_subscription_count() >= subs
                and self.pub_est.get_subscription_count() >= 1
            )
        )

    def spin_until(self, cond, timeout=10.0):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)
        return cond()

    def settle(self, seconds=0.2):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    @staticmethod
    def measurement(k, speed=W0, i_q=0.05, u_q=1.0, names=('motor', 'motor_u_q')):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(sample_ns(k, FS), 1_000_000_000)
        m.name = list(names)
        m.position = [0.0, math.nan]
        m.velocity = [speed, math.nan]
        m.effort = [i_q, u_q]
        return m

    def send(self, k, with_estimates=True, est=(0.0, 0.0, 0.0), **kw):
        self.pub_meas.publish(self.measurement(k, **kw))
        if with_estimates:
            e = JointState()
            e.header.stamp = self.measurement(k).header.stamp
            e.name = ['z_1_2', 'z_1_3', 'z_2_2']
            e.position = list(est)
            self.pub_est.publish(e)

    def destroy(self):
        self.ex.shutdown()
        for n in (self.ctrl, self.obs, self.io):
            if n is not None:
                n.destroy_node()


def test_bad_measurements_never_actuate_and_are_counted_by_cause():
    with RosContext() as ctx:
        rig = Rig(ctx)
        for k in range(5):
            rig.send(k)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 4)
        rig.settle(0.1)
        n_cmd, n_dec = len(rig.ctrl.decisions), len(rig.decided)
        bad = [
            {'speed': math.nan},  # non-finite
            {'i_q': math.inf},  # non-finite
            {
                'speed': 1e4,
                'names': ('wheel', 'wheel_u_q'),
            },  # wrong joint names (a huge speed if it were used)
        ]
        for kw in bad:
            rig.send(5, with_estimates=False, **kw)
        short = rig.measurement(5, speed=1e4)
        short.velocity = []  # wrong array length
        rig.pub_meas.publish(short)
        rig.send(4, with_estimates=False, speed=800.0)  # duplicate stamp
        rig.send(3, with_estimates=False, speed=800.0)  # out of order
        rig.send(5, with_estimates=False, speed=1e308)  # finite, but no motor turns so fast
        rig.send(5, with_estimates=False, i_q=-120.0)  # more than the voltage limit can drive
        assert rig.spin_until(lambda: rig.ctrl.rejects.total >= 8)
        rig.settle()
        c = rig.ctrl.rejects.counts
        assert (
            c['non_finite'] == 2 and c['bad_layout'] == 2 and c['duplicate_or_out_of_order'] == 2
        )
        assert c['implausible'] == 2
        assert (
            rig.ctrl.last_k == 4 and len(rig.ctrl.decisions) == n_cmd and len(rig.decided) == n_dec
        )
        # bad estimates are rejected too
        e = JointState()
        e.header.stamp = rig.measurement(5).header.stamp
        e.name = ['z_1_2', 'z_1_3', 'z_2_2']
        e.position = [math.nan, 0.0, 0.0]
        rig.pub_est.publish(e)
        assert rig.spin_until(lambda: rig.ctrl.rejects.counts['non_finite'] == 3)
        # good data again: resumes
        rig.send(5)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 5)
        rig.settle(0.1)
        assert len(rig.decided) == n_dec + 1
        rig.destroy()


def test_clock_jump_back_resets_and_resumes_cleanly():
    with RosContext({'clock_reset_s': 0.0002}) as ctx:  # 4 samples
        rig = Rig(ctx)
        for k in range(20):
            rig.send(k)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 19)
        rig.settle(0.1)
        n_cmd = len(rig.commands)
        rig.send(2, speed=800.0)  # the clock jumped back: a restarted simulation, or one message
        rig.send(3, speed=800.0)
        assert rig.spin_until(lambda: rig.ctrl.rejects.counts['clock_jumped_back'] == 2)
        rig.settle(0.1)
        assert len(rig.commands) == n_cmd  # neither actuates nor resets anything
        assert rig.ctrl.last_k == 19 and rig.ctrl.counters()['timeline_restarts'] == 0
        rig.send(20)  # the old timeline goes on: one message cannot reset the controller
        assert rig.spin_until(lambda: rig.ctrl.last_k == 20)
        for k in (2, 3):  # a restart: rejected until 3 consecutive messages confirm it
            rig.send(k)
        assert rig.spin_until(lambda: rig.ctrl.rejects.counts['clock_jumped_back'] == 4)
        rig.send(4)  # the third: the new timeline starts here, and its first sample fires
        assert rig.spin_until(lambda: rig.ctrl.last_k == 4)
        assert rig.spin_until(lambda: len(rig.commands) == n_cmd + 1)
        d = rig.ctrl.counters()
        assert d['timeline_restarts'] == 1 and d['triggers'] == 1
        assert d['triggers_total'] == d['commands_total'] == len(rig.commands)
        rig.destroy()


@pytest.mark.parametrize('policy', ['zero_feedforward', 'hold_command'])
def test_stale_estimates_follow_the_policy_and_recover(policy):
    with RosContext({'estimate_loss_policy': policy, 'estimate_timeout_samples': 5}) as ctx:
        rig = Rig(ctx)
        big = (7.0e4, 0.0, 0.0)  # a loaded motor: d1 = T_L / J
        for k in range(10):  # an observer that keeps up: each sample in turn
            rig.send(k, est=big)
            assert rig.spin_until(lambda: rig.ctrl.last_k == k)
        assert rig.ctrl.stale_samples == 0
        n_cmd = len(rig.commands)
        for k in range(10, 30):  # the observer went silent
            rig.send(k, with_estimates=False)
        assert rig.spin_until(lambda: rig.ctrl.last_k == 29)
        rig.settle(0.1)
        assert rig.ctrl.estimates_stale and rig.ctrl.stale_samples == 30 - 15  # k = 15..29
        if policy == 'hold_command':
            assert len(rig.commands) == n_cmd  # nothing sent, the last command stays
        else:
            assert (
                len(rig.commands) > n_cmd
            )  # dropping the 7e4 rad/s^2 feedforward moves w by volts
        for k in range(30, 35):  # the observer is back
            rig.send(k, est=big)
            assert rig.spin_until(lambda: rig.ctrl.last_k == k)
        assert not rig.ctrl.estimates_stale
        rig.destroy()


def test_observer_rejects_bad_measurements_and_publishes_nothing_for_them():
    with RosContext() as ctx:
        rig = Rig(ctx, with_observer=True)
        for k in range(3):
            rig.send(k, with_estimates=False)
        assert rig.spin_until(lambda: len(rig.estimates) == 3)
        rig.send(3, with_estimates=False, u_q=math.nan)
        rig.send(3, with_estimates=False, names=('motor',))
        rig.send(1, with_estimates=False)
        rig.send(2, with_estimates=False, speed=800.0)  # the last stamp with other values
        assert rig.spin_until(lambda: rig.obs.rejects.total == 4)
        rig.settle(0.1)
        assert len(rig.estimates) == 3
        assert rig.obs.rejects.counts == {
            'non_finite': 1,
            'bad_layout': 1,
            'duplicate_or_out_of_order': 2,
        }
        # the last measurement again, unchanged: a re-offer; its estimates again, not a step
        steps = rig.obs.steps
        rig.send(2, with_estimates=False)
        assert rig.spin_until(lambda: len(rig.estimates) == 4)
        rig.settle(0.1)
        assert len(rig.estimates) == 4 and rig.obs.reoffers == 1 and rig.obs.steps == steps
        assert rig.estimates[3].header.stamp == rig.estimates[2].header.stamp
        assert list(rig.estimates[3].position) == list(rig.estimates[2].position)
        assert rig.obs.rejects.total == 4
        rig.estimates.pop()
        rig.send(3, with_estimates=False)
        assert rig.spin_until(lambda: len(rig.estimates) == 4)
        assert all(math.isfinite(v) for v in rig.estimates[-1].position)
        rig.destroy()
